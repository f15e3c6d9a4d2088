//! vslam-sim.
