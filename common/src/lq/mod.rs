//! The linear-quadratic algebra and the cost: zero-order-hold discretisation, the DARE and
//! LQR gains, and the cost terms of the optimal-control problem.

pub mod cost;
pub mod discretize;
pub mod lqr;
