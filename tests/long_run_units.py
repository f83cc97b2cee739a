"""Units for tests/test_long_runs.py, importable by spawned worker processes."""
import os
import signal
import time


def square_or_die(item):
    """``(x, flag_dir)``: x² — except x = 3 kills its worker the first time, x = 5 every time."""
    x, flag_dir = item
    flag = os.path.join(flag_dir, "killed-3")
    if x == 3 and not os.path.exists(flag):
        open(flag, "w").close()
        os.kill(os.getpid(), signal.SIGKILL)
    if x == 5:
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.01)
    return x * x
