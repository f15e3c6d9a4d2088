//! vslam: EKF visual SLAM (placeholder facade).
