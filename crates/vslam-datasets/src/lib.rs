//! vslam-datasets.
