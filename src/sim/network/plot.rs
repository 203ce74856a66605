//! The top view of an oriented network with its error ellipses (PNG and SVG).
