//! SoftStar (in progress).
