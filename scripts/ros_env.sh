#!/usr/bin/env bash
# Source me: keep DDS on this machine and give this run its own domain and log directory.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( ( $$ % 200 ) + 20 ))}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$(mktemp -d -t mats_ros_log.XXXXXX)}"
export RCUTILS_LOGGING_BUFFERED_STREAM=1
