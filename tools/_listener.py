"""An rclpy node of a tool's own process, with its own context and a spin thread (import after
``_bootstrap.ensure_venv``).

Subclasses make their subscriptions and publishers in ``__init__`` after calling this one's,
then call ``start()``; ``close()`` ends the spin and destroys the node.
"""

import threading

import rclpy


class Listener:
    """``self.node`` named ``name`` in ``namespace``, spun by a daemon thread once started."""

    def __init__(self, name, namespace):
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, namespace=namespace, context=self.context)
        self.lock = threading.Lock()
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)

    def start(self):
        self.thread.start()

    def _spin(self):
        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except Exception:  # shut down under the executor
            pass

    def close(self):
        rclpy.try_shutdown(context=self.context)
        self.thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
