//! advswarm wire protocol.
