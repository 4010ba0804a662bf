"""``mdc-bench``: rate, latency, CPU and memory of the MDC runtime against bare rclpy.

Parts: ``echo``/``source`` (the bare-rclpy baseline), ``observer`` (rates and latencies from
commands), ``harness`` (processes, CPU, memory, reaping), ``scenarios`` (what is run at each n),
``core_bench`` (A + eig throughput), ``report`` (tables, targets, plot), ``cli`` (the command).
"""


def main(argv=None):
    """The ``mdc-bench`` console script (see ``cli``).

    Imported on call so that the small ROS programs of this package (``python -m
    mdc_ros.bench.echo``, the baseline) load only rclpy, not numpy and the harness.
    """
    from .cli import main as bench_main

    return bench_main(argv)
