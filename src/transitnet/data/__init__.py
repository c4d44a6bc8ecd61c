"""City data: the `City` model, loaders for the supported formats, validation and the registry."""

from transitnet.data.city import City, DesignConstraints, ExistingRoute
from transitnet.data.loaders import load_city_folder, load_mumford
from transitnet.data.registry import load_city, DATASETS

__all__ = ["City", "DesignConstraints", "ExistingRoute", "load_city_folder", "load_mumford",
           "load_city", "DATASETS"]
