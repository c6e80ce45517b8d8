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

/// `c (m x n) = a' (m x k) * b' (k x n)`, or `c += ...` with `accumulate`.
///
/// `a'` is `a` (stored m x k) or, with `a_t`, the transpose of `a` (stored k x m); likewise `b'`
/// is `b` (k x n) or the transpose of `b` (stored n x k). With [`Precision::Bf16`] (and AMX
/// here, see [`super::bf16_available`]) the operands are rounded to bf16 and summed in f32.
#[allow(clippy::too_many_arguments)]
pub fn matmul(
    c: &mut [f32],
    a: &[f32],
    a_t: bool,
    b: &[f32],
    b_t: bool,
    m: usize,
    n: usize,
    k: usize,
    accumulate: bool,
    precision: Precision,
) {
    // These checks are the safety argument of the call below: every index the kernel touches,
    // (i, j) of c, (i, p) of a' and (p, j) of b', lies inside its slice.
    assert_eq!(c.len(), m * n, "matmul: c is not m x n");
    assert_eq!(a.len(), m * k, "matmul: a is not m x k");
    assert_eq!(b.len(), k * n, "matmul: b is not k x n");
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
    if precision == Precision::Bf16 && m.min(n).min(k) >= BF16_MIN_DIM && super::bf16_available() {
        super::amx::matmul_bf16(c, a, a_t, b, b_t, m, n, k, accumulate);
        return;
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = precision;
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
            matmul(&mut c, &a, a_t, &b, b_t, m, n, k, false, Precision::F32);
            let expected = naive(&a, a_t, &b, b_t, m, n, k);
            for (x, y) in c.iter().zip(&expected) {
                assert!((x - y).abs() < 1e-4, "{a_t} {b_t}");
            }
            // Accumulate adds to what is there.
            matmul(&mut c, &a, a_t, &b, b_t, m, n, k, true, Precision::F32);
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
        matmul(&mut c, &a, false, &b, true, m, n, k, false, Precision::F32);
        let expected = naive(&a, false, &b, true, m, n, k);
        for (x, y) in c.iter().zip(&expected) {
            assert!((x - y).abs() < 1e-3);
        }
    }
}
