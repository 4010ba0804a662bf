"""The calling thread's scheduler account, from Linux ``/proc/thread-self/schedstat``."""

import os
import threading


class ThreadClock:
    """ns the calling thread spent on a CPU and runnable but waiting for one: it tells a stall
    of a loaded machine (waiting for a CPU) from one where the thread was blocked or asleep."""

    def __init__(self):
        self.fd, self.thread = None, None

    def read(self):
        """``(on_cpu_ns, waiting_ns)`` of the calling thread, or None where the kernel keeps no
        schedstat."""
        if self.thread != threading.get_native_id():  # the file names the thread that opens it
            if self.fd is not None:
                os.close(self.fd)
            self.thread = threading.get_native_id()
            try:
                self.fd = os.open('/proc/thread-self/schedstat', os.O_RDONLY)
            except OSError:
                self.fd = None
        if self.fd is not None:
            try:
                on_cpu, waiting = os.pread(self.fd, 128, 0).split()[:2]
                return int(on_cpu), int(waiting)
            except (OSError, ValueError):
                pass
        return None
