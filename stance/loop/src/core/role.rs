//! The loop's three roles: the wire's ([`stance_common::wire::role::Role`]), named here for
//! the rooms of the loop.

pub use stance_common::wire::role::Role;
