"""The process pool of a run (`--jobs J`): workers that leave Ctrl-C to the parent, die with it
and never hold its folder lock; results recorded by the parent alone; a bounded stop.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor

from transitnet.errors import ExperimentInterrupted

def _init_worker(parent_pid: int) -> None:
    """Workers leave Ctrl-C to the parent, which stops them; they die with the parent and do not
    hold the folder lock.

    A worker orphaned by a parent killed outright (`kill -9`) would finish its design alone and
    then wait for ever on the pool's queue; it shared the parent's lock on DIR/.lock (one open
    file description), so every rerun was refused. Now the kernel kills it when the parent goes
    (`die_with_parent`), and it closes its copy of the lock, so DIR/.lock is held exactly while
    the run's own process lives. A design file it may still be writing is written atomically,
    and only the parent records rows."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from transitnet.experiments.run_folder import forget_locks_in_child

    forget_locks_in_child()
    die_with_parent(parent_pid)


PARENT_POLL_S = 0.5
"""How often a worker's parent-watch checks that its parent still lives (where no
PR_SET_PDEATHSIG exists)."""


def die_with_parent(parent_pid: int) -> None:
    """End this (forked) process as soon as `parent_pid` is no longer its parent.

    Linux: prctl(PR_SET_PDEATHSIG, SIGKILL), the kernel's own signal at the parent's death;
    everywhere: a daemon thread that polls os.getppid() (the fallback, and a second guard)."""
    import signal
    import threading

    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError, TypeError):
        pass  # not Linux: the watch below does it
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)

    def watch():
        while True:
            time.sleep(PARENT_POLL_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="transitnet-parent-watch", daemon=True).start()



def run_pool(tasks: list, worker, *, jobs: int, record) -> None:
    """Run `worker(task)` for every task in `jobs` worker processes and `record(*result)` each
    result in this process as it comes; Ctrl-C cancels the queue and terminates the workers.

    While the pool runs, SIGINT only sets a flag that the loop polls: a KeyboardInterrupt raised
    at an arbitrary point landed inside the pool's or threading's own lock handling ("release
    unlocked lock" tracebacks), inside `record`, or (a second Ctrl-C) inside the cleanup and
    the interpreter's exit joins. The cleanup is bounded: workers terminated, then killed."""
    import multiprocessing as mp
    import signal
    import threading
    from concurrent.futures import FIRST_COMPLETED, wait

    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    interrupted = []
    # a run whose SIGINT is ignored (started in the background) keeps ignoring it
    main = (threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN)
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.append(True)) if main else None
    errors = []
    try:
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx,
                                   initializer=_init_worker, initargs=(os.getpid(),))
        pending = set()
        try:
            pending = {pool.submit(worker, t) for t in tasks}
            while pending and not interrupted:
                done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                for f in done:  # finished rows are recorded even when Ctrl-C came meanwhile
                    if f.cancelled():
                        continue
                    try:
                        result = f.result()
                    except Exception as exc:  # stop queued jobs, keep what running ones finish
                        if not errors:
                            for g in pending:
                                g.cancel()
                        errors.append(exc)
                        continue
                    record(*result)
        except BaseException:
            _stop_pool(pool, pending)
            raise
        if interrupted:
            _stop_pool(pool, pending)
            raise ExperimentInterrupted()
        pool.shutdown(wait=True)
    finally:
        if main:
            signal.signal(signal.SIGINT, signal.SIG_DFL if previous is None else previous)
    if errors:
        raise errors[0]


def _stop_pool(pool: ProcessPoolExecutor, pending) -> None:
    """Cancel the queue, end the workers (SIGTERM, then SIGKILL) and the pool's manager thread,
    each wait bounded, so nothing is left for the interpreter's exit to join."""
    for g in pending:
        g.cancel()
    procs = list((getattr(pool, "_processes", None) or {}).values())
    # taken before shutdown(), which sets the pool's reference to None: read after it, the
    # thread was never joined and the guard below never ran
    manager = getattr(pool, "_executor_manager_thread", None)
    for p in procs:
        p.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.join(5.0)
        if p.is_alive():
            p.kill()
            p.join(1.0)
    if manager is not None:
        manager.join(5.0)
        # the pool is gone: the interpreter's exit hook must not wake its pipe, which the
        # manager thread closes unlocked (a race into "Exception ignored … Bad file descriptor"
        # after Ctrl-C)
        try:
            from concurrent.futures import process as _cfp

            _cfp._threads_wakeups.pop(manager, None)
        except (ImportError, AttributeError, TypeError):
            pass


