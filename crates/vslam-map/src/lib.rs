//! vslam-map.
