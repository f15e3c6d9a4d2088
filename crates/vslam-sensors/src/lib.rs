//! vslam-sensors.
