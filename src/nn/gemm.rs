//! A safe matrix product over the `gemm` crate (AVX-512/AVX2 kernels, rayon threads), or over
//! AMX tiles with bf16 operands when [`Precision::Bf16`] is asked for and the CPU has them.
//!
//! All matrices are dense row-major `f32` slices; an operand may be used transposed. The
//! dimension checks below are what makes the one `unsafe` call sound.

use super::Precision;

/// Products smaller than this many multiply-adds run on one thread (threading costs more).
const PARALLEL_MIN_MACS: usize = 1 << 20;

/// Products with a dimension below this stay f32 with `Precision::Bf16` too: padding to the
/// tiles' 32 would waste more than the tiles gain (the networks' 2-, 9- and 18-wide heads).
const BF16_MIN_DIM: usize = 32;

/// How a matrix operand is stored, relative to how the product uses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stored {
    /// Stored as used: `a'` = `a` (m x k), `b'` = `b` (k x n).
    AsUsed,
    /// Stored transposed: `a` holds k x m, `b` holds n x k.
    Transposed,
}

/// One operand of [`matmul`]: row-major values and how they are stored.
#[derive(Debug, Clone, Copy)]
pub struct Operand<'a> {
    /// The values, row-major.
    pub values: &'a [f32],
    /// Whether they are the matrix or its transpose.
    pub stored: Stored,
}

impl<'a> Operand<'a> {
    /// The matrix as stored.
    pub fn plain(values: &'a [f32]) -> Self {
        Operand {
            values,
            stored: Stored::AsUsed,
        }
    }

    /// The transpose of what is stored.
    pub fn transposed(values: &'a [f32]) -> Self {
        Operand {
            values,
            stored: Stored::Transposed,
        }
    }

    fn is_transposed(&self) -> bool {
        self.stored == Stored::Transposed
    }
}

/// The sizes of a product `c (m x n) = a' (m x k) * b' (k x n)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    /// Rows of `c` and `a'`.
    pub m: usize,
    /// Columns of `c` and `b'`.
    pub n: usize,
    /// The summed dimension: columns of `a'`, rows of `b'`.
    pub k: usize,
}

/// Whether the product replaces `c` or is added to it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// `c = a' b'`.
    Overwrite,
    /// `c += a' b'`.
    Accumulate,
}

/// `c (m x n) = a' (m x k) * b' (k x n)`, or `c += ...` with [`Output::Accumulate`].
///
/// `a'` is `a` (stored m x k) or, with [`Stored::Transposed`], the transpose of `a` (stored
/// k x m); likewise `b'` is `b` (k x n) or the transpose of `b` (stored n x k). With
/// [`Precision::Bf16`] (and AMX here, see [`super::bf16_available`]) the operands are rounded to
/// bf16 and summed in f32.
pub fn matmul(
    c: &mut [f32],
    a: Operand<'_>,
    b: Operand<'_>,
    dims: Dims,
    output: Output,
    precision: Precision,
) {
    let Dims { m, n, k } = dims;
    let accumulate = output == Output::Accumulate;
    let (a_t, b_t) = (a.is_transposed(), b.is_transposed());
    // These checks are the safety argument of the call below: every index the kernel touches,
    // (i, j) of c, (i, p) of a' and (p, j) of b', lies inside its slice.
    assert_eq!(c.len(), m * n, "matmul: c is not m x n");
    assert_eq!(a.values.len(), m * k, "matmul: a is not m x k");
    assert_eq!(b.values.len(), k * n, "matmul: b is not k x n");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c.fill(0.0);
        }
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if precision == Precision::Bf16
        && m.min(n).min(k) >= BF16_MIN_DIM
        && let Some(tiles) = super::amx::Tiles::get()
    {
        super::amx::matmul_bf16(tiles, c, a, b, dims, output);
        return;
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = precision;
    let (a, b) = (a.values, b.values);
    let (a_rs, a_cs) = if a_t {
        (1, m as isize)
    } else {
        (k as isize, 1)
    };
    let (b_rs, b_cs) = if b_t {
        (1, k as isize)
    } else {
        (n as isize, 1)
    };
    let parallelism = if m * n * k >= PARALLEL_MIN_MACS {
        gemm::Parallelism::Rayon(rayon::current_num_threads())
    } else {
        gemm::Parallelism::None
    };
    // SAFETY: the pointers come from live slices borrowed for the whole call (`c` exclusively),
    // and with the strides above the kernel reads a' at i * a_rs + p * a_cs < m * k, b' at
    // p * b_rs + j * b_cs < k * n and writes c at i * n + j < m * n, which the asserts guarantee
    // are within the slices. `c` cannot alias `a` or `b` (a mutable and shared borrow).
    #[allow(unsafe_code)]
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            b_cs,
            b_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn op(values: &[f32], transposed: bool) -> Operand<'_> {
        if transposed {
            Operand::transposed(values)
        } else {
            Operand::plain(values)
        }
    }

    /// The product in f64, `a'` and `b'` as in [`matmul`].
    pub(crate) fn naive_f64(
        a: &[f32],
        a_t: bool,
        b: &[f32],
        b_t: bool,
        m: usize,
        n: usize,
        k: usize,
    ) -> Vec<f64> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                let mut s = 0.0f64;
                for p in 0..k {
                    let x = if a_t { a[p * m + i] } else { a[i * k + p] };
                    let y = if b_t { b[j * k + p] } else { b[p * n + j] };
                    s += f64::from(x) * f64::from(y);
                }
                c[i * n + j] = s;
            }
        }
        c
    }

    fn naive(a: &[f32], a_t: bool, b: &[f32], b_t: bool, m: usize, n: usize, k: usize) -> Vec<f32> {
        naive_f64(a, a_t, b, b_t, m, n, k)
            .into_iter()
            .map(|v| v as f32)
            .collect()
    }

    #[test]
    fn all_transpose_combinations_agree_with_the_naive_product() {
        let (m, n, k) = (37, 29, 53);
        let a: Vec<f32> = (0..m * k)
            .map(|i| ((i * 7 % 13) as f32 - 6.0) / 5.0)
            .collect();
        let b: Vec<f32> = (0..k * n)
            .map(|i| ((i * 5 % 11) as f32 - 5.0) / 4.0)
            .collect();
        for (a_t, b_t) in [(false, false), (true, false), (false, true), (true, true)] {
            let mut c = vec![1.0; m * n];
            matmul(
                &mut c,
                op(&a, a_t),
                op(&b, b_t),
                Dims { m, n, k },
                Output::Overwrite,
                Precision::F32,
            );
            let expected = naive(&a, a_t, &b, b_t, m, n, k);
            for (x, y) in c.iter().zip(&expected) {
                assert!((x - y).abs() < 1e-4, "{a_t} {b_t}");
            }
            // Accumulate adds to what is there.
            matmul(
                &mut c,
                op(&a, a_t),
                op(&b, b_t),
                Dims { m, n, k },
                Output::Accumulate,
                Precision::F32,
            );
            for (x, y) in c.iter().zip(&expected) {
                assert!((x - 2.0 * y).abs() < 2e-4);
            }
        }
    }

    #[test]
    fn a_large_product_is_right_too() {
        let (m, n, k) = (256, 200, 300);
        let a: Vec<f32> = (0..m * k).map(|i| ((i % 17) as f32 - 8.0) / 9.0).collect();
        let b: Vec<f32> = (0..k * n).map(|i| ((i % 19) as f32 - 9.0) / 7.0).collect();
        let mut c = vec![0.0; m * n];
        matmul(
            &mut c,
            Operand::plain(&a),
            Operand::transposed(&b),
            Dims { m, n, k },
            Output::Overwrite,
            Precision::F32,
        );
        let expected = naive(&a, false, &b, true, m, n, k);
        for (x, y) in c.iter().zip(&expected) {
            assert!((x - y).abs() < 1e-3);
        }
    }
}
