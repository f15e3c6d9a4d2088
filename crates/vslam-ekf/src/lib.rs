//! vslam-ekf.
