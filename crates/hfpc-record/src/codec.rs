//! JSON encoding and JSON Schema of every bus message: the codec of the contract crate
//! (`hfpc_msgs::codec`, feature `json`), where each message's JSON form is generated from its
//! one declaration. Recordings use it through this module.

pub use hfpc_msgs::codec::*;
