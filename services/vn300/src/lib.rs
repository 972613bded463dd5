//! The VN-300 driver's logic, usable without the process: conversion of decoded packets to
//! trolley messages ([`convert`]), the configuration dialogue ([`configure`]), the driver
//! configuration ([`config`]). `trolley replay` and `trolley sim` use the same code.

pub mod cli;
pub mod config;
pub mod configure;
pub mod convert;
pub mod link;
