//! Manager-based robot environments and tasks.
