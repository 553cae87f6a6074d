//! advswarm agent core.
