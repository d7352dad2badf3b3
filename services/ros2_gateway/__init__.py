"""ROS 2 gateway: agv-nav's messages on the rmw_zenoh wire (``mapping``) and its node (``node``)."""
