//! How a matrix operand is laid out: shared by the matrix products
//! (`linalg`) and the profiler's record of them (`profile`), so that neither
//! imports the other's types.

/// Whether a matrix operand is used as stored or transposed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Op {
    /// As stored (row-major).
    N,
    /// Transposed: the stored matrix is the transpose of the operand.
    T,
}
