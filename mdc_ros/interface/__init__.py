"""What every side of the runtime shares, without ROS: topic names (``topics``), QoS profiles
by role (``qos``), the parameter table (``params``) and the launcher's contract with its
children (``process``).

The nodes translate these into rclpy objects (``mdc_ros.nodes.qos``, ``mdc_ros.nodes.params``);
the launcher, the bench, the tools and the tests read them directly. Imports nothing above
``mdc_ros.core``.
"""
