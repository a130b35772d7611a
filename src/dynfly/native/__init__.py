"""Native CPU kernels, compiled on first use with the machine's C compiler (:mod:`dynfly.native.build`)."""
