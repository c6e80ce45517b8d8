//! Matrix products on Intel AMX tiles: bf16 operands, f32 accumulation (`TDPBF16PS`).
//!
//! Why: on this project's machine (a 2-core Xeon with AMX), the f32 AVX-512 kernels of the `gemm`
//! crate reach 160-300 GFLOP/s; the tile unit multiplies bf16 pairs into f32 sums at several times
//! that (docs/PERFORMANCE.md). Rounding the operands to bf16 (8 significant bits, relative error
//! 2^-9) is what mixed-precision training does on every GPU; sums, weights, gradients' updates
//! and every element-wise pass stay f32.
//!
//! Layout: `a'` (m x k) is packed to bf16 rows padded to `mp x kp` (multiples of 32); `b'` (k x n)
//! to the VNNI layout the tiles want, blocks of 16 columns, each `kp / 2` rows of 16 (even, odd)
//! pairs. The micro-kernel keeps a 32 x 32 block of `c` in four tiles, two 16 x 32 tiles of `a'`
//! and two 16-column tiles of `b'`, and runs the whole k loop, so every element of `c` is summed in
//! one fixed order whatever the number of threads (seeded runs stay bit-identical).
//!
//! The tile unit needs the kernel's permission (`arch_prctl(ARCH_REQ_XCOMP_PERM)`), asked for once
//! by [`available`]; where it is refused or the CPU lacks AMX, callers use the f32 path.
#![allow(unsafe_code)]

use std::arch::asm;
use std::arch::x86_64::{
    __m512i, __mmask16, _mm512_cvtne2ps_pbh, _mm512_i32scatter_epi32, _mm512_maskz_loadu_ps,
    _mm512_mullo_epi32, _mm512_permutexvar_epi16, _mm512_set_epi16, _mm512_set_epi32,
    _mm512_set1_epi32, _mm512_storeu_si512,
};
use std::cell::RefCell;
use std::sync::OnceLock;

use rayon::prelude::*;

use super::gemm::{Dims, Operand, Output, Stored};

/// The tile configuration: palette 1, tiles 0-7 all 16 rows of 64 bytes.
#[repr(C, align(64))]
struct TileConfig {
    palette: u8,
    start_row: u8,
    reserved: [u8; 14],
    bytes_per_row: [u16; 16],
    rows: [u8; 16],
}

const TILE_CONFIG: TileConfig = TileConfig {
    palette: 1,
    start_row: 0,
    reserved: [0; 14],
    bytes_per_row: [64, 64, 64, 64, 64, 64, 64, 64, 0, 0, 0, 0, 0, 0, 0, 0],
    rows: [16, 16, 16, 16, 16, 16, 16, 16, 0, 0, 0, 0, 0, 0, 0, 0],
};

/// Whether bf16 products can run here: AMX-TILE and AMX-BF16 (CPUID leaf 7), AVX-512 BF16 for
/// the packing, and the kernel's permission to use tile data. Asked once per process.
pub fn available() -> bool {
    static AVAILABLE: OnceLock<bool> = OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        if !cpu_has_amx() {
            return false;
        }
        const ARCH_REQ_XCOMP_PERM: libc::c_long = 0x1023;
        const XFEATURE_XTILEDATA: libc::c_long = 18;
        // SAFETY: arch_prctl(ARCH_REQ_XCOMP_PERM) only asks the kernel to let this process use the
        // tile-data register state; it reads and writes no memory of ours.
        let status = unsafe {
            libc::syscall(
                libc::SYS_arch_prctl,
                ARCH_REQ_XCOMP_PERM,
                XFEATURE_XTILEDATA,
            )
        };
        status == 0
    })
}

/// Whether the CPU reports AMX-TILE, AMX-BF16 and AVX-512 BF16 (whatever the kernel allows).
pub fn cpu_has_amx() -> bool {
    if !(std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512bw")
        && std::arch::is_x86_feature_detected!("avx512bf16"))
    {
        return false;
    }
    // CPUID.(EAX=7, ECX=0):EDX bit 24 = AMX-TILE, bit 22 = AMX-BF16.
    let leaf7 = std::arch::x86_64::__cpuid_count(7, 0);
    leaf7.edx & (1 << 24) != 0 && leaf7.edx & (1 << 22) != 0
}

thread_local! {
    /// Packed operands, reused across calls on the calling thread (no allocation per step).
    static PACKED: RefCell<(Vec<u16>, Vec<u16>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

/// Proof that this process may run the tile instructions: only [`Tiles::get`] makes one, after
/// [`available`] said yes, so a safe function that takes it cannot reach an AMX instruction on a
/// CPU (or under a kernel) without them.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Tiles(());

impl Tiles {
    /// The proof, where AMX tiles and AVX-512 BF16 can be used here.
    pub(crate) fn get() -> Option<Tiles> {
        available().then_some(Tiles(()))
    }
}

/// `c (m x n) = a' (m x k) * b' (k x n)` (or `+=` with [`Output::Accumulate`]) with bf16
/// operands; the arguments mean what they mean in [`super::gemm::matmul`].
pub(crate) fn matmul_bf16(
    _tiles: Tiles,
    c: &mut [f32],
    a: Operand<'_>,
    b: Operand<'_>,
    dims: Dims,
    output: Output,
) {
    let Dims { m, n, k } = dims;
    assert!(c.len() == m * n && a.values.len() == m * k && b.values.len() == k * n);
    // A rayon worker waiting inside the packing below may steal the product of another network
    // (another training on the pool) and come back here: it then packs into buffers of its own.
    PACKED.with(|cell| match cell.try_borrow_mut() {
        Ok(mut buffers) => {
            let (packed_a, packed_b) = &mut *buffers;
            pack_and_multiply(c, a, b, dims, output, (packed_a, packed_b));
        }
        Err(_) => {
            let (mut packed_a, mut packed_b) = (Vec::new(), Vec::new());
            pack_and_multiply(c, a, b, dims, output, (&mut packed_a, &mut packed_b));
        }
    });
}

fn pack_and_multiply(
    c: &mut [f32],
    a: Operand<'_>,
    b: Operand<'_>,
    Dims { m, n, k }: Dims,
    output: Output,
    (packed_a, packed_b): (&mut Vec<u16>, &mut Vec<u16>),
) {
    let accumulate = output == Output::Accumulate;
    let (a_t, b_t) = (
        a.stored == Stored::Transposed,
        b.stored == Stored::Transposed,
    );
    let (a, b) = (a.values, b.values);
    let (mp, np, kp) = (
        m.div_ceil(32) * 32,
        n.div_ceil(32) * 32,
        k.div_ceil(32) * 32,
    );
    if packed_a.len() < mp * kp {
        packed_a.resize(mp * kp, 0);
    }
    if packed_b.len() < np * kp {
        packed_b.resize(np * kp, 0);
    }
    let (packed_a, packed_b) = (&mut packed_a[..mp * kp], &mut packed_b[..np * kp]);
    rayon::join(
        || {
            packed_a
                .par_chunks_mut(32 * kp)
                .enumerate()
                // SAFETY: `available` saw AVX-512 F/BW/BF16; the chunk is 32 padded rows.
                .for_each(|(ib, rows)| unsafe { pack_a_rows(a, a_t, m, k, kp, ib * 32, rows) })
        },
        || {
            packed_b
                .par_chunks_mut(16 * kp)
                .enumerate()
                // SAFETY: as above; the chunk is one 16-column block.
                .for_each(|(nb, block)| unsafe { pack_b_block(b, b_t, k, n, kp, nb, block) })
        },
    );
    multiply(c, packed_a, packed_b, m, n, kp, accumulate);
}

/// The output as raw address, for tasks that write disjoint 32 x 32 blocks of it.
#[derive(Clone, Copy)]
struct OutPtr(*mut f32);
// SAFETY: the tasks below write disjoint blocks of `c`, which outlives them (rayon scope).
unsafe impl Send for OutPtr {}
unsafe impl Sync for OutPtr {}

fn multiply(
    c: &mut [f32],
    packed_a: &[u16],
    packed_b: &[u16],
    m: usize,
    n: usize,
    kp: usize,
    accumulate: bool,
) {
    let (row_blocks, col_blocks) = (m.div_ceil(32), n.div_ceil(32));
    let blocks = row_blocks * col_blocks;
    let threads = rayon::current_num_threads().max(1);
    // A few tasks per thread, each a run of blocks in row-major order (a' block stays in L1).
    let per_task = blocks.div_ceil(threads * 2).max(1);
    let out = OutPtr(c.as_mut_ptr());
    (0..blocks.div_ceil(per_task))
        .into_par_iter()
        .for_each(move |task| {
            let out = out;
            let mut scratch = [0f32; 32 * 32];
            // SAFETY: `available` granted tile use; the configuration matches the kernel's tiles.
            unsafe { asm!("ldtilecfg [{}]", in(reg) &TILE_CONFIG, options(nostack, readonly)) };
            for block in task * per_task..((task + 1) * per_task).min(blocks) {
                let (i0, j0) = ((block / col_blocks) * 32, (block % col_blocks) * 32);
                let a_block = &packed_a[i0 * kp..(i0 + 32) * kp];
                let b_pair = &packed_b[(j0 / 16) * 16 * kp..(j0 / 16 + 2) * 16 * kp];
                if i0 + 32 <= m && j0 + 32 <= n {
                    // SAFETY: rows i0..i0+32 and columns j0..j0+32 lie inside c (m x n, row
                    // stride n); no other task writes this block.
                    unsafe { kernel(a_block, b_pair, kp, out.0.add(i0 * n + j0), n, accumulate) };
                } else {
                    let (rows, cols) = ((m - i0).min(32), (n - j0).min(32));
                    for r in 0..rows {
                        for q in 0..cols {
                            // SAFETY: (i0 + r, j0 + q) is inside c, written by this task only.
                            scratch[r * 32 + q] = if accumulate {
                                unsafe { *out.0.add((i0 + r) * n + j0 + q) }
                            } else {
                                0.0
                            };
                        }
                    }
                    // SAFETY: scratch is 32 x 32 with row stride 32.
                    unsafe { kernel(a_block, b_pair, kp, scratch.as_mut_ptr(), 32, true) };
                    for r in 0..rows {
                        for q in 0..cols {
                            // SAFETY: as above.
                            unsafe { *out.0.add((i0 + r) * n + j0 + q) = scratch[r * 32 + q] };
                        }
                    }
                }
            }
            // SAFETY: returns the tile state; nothing else on this thread uses tiles.
            unsafe { asm!("tilerelease", options(nostack, nomem)) };
        });
}

/// One 32 x 32 block: `c += a_block * b_pair` (or `=` without `load`), the whole k loop.
///
/// # Safety
/// Tiles configured with [`TILE_CONFIG`] on this thread; `c` points at 32 rows of 32 writable
/// floats with row stride `c_stride` floats; `a_block` is 32 x kp, `b_pair` two VNNI blocks.
#[inline]
unsafe fn kernel(
    a_block: &[u16],
    b_pair: &[u16],
    kp: usize,
    c: *mut f32,
    c_stride: usize,
    load: bool,
) {
    debug_assert!(a_block.len() == 32 * kp && b_pair.len() == 32 * kp);
    let c_bytes = c_stride * 4;
    let a_bytes = kp * 2;
    let (a0, a1) = (a_block.as_ptr(), a_block[16 * kp..].as_ptr());
    let (b0, b1) = (b_pair.as_ptr(), b_pair[16 * kp..].as_ptr());
    // SAFETY (whole block): every address below is inside the slices or the c block described in
    // the contract: tile loads of 16 rows x 64 bytes at strides a_bytes (a), 64 (b) and c_bytes.
    unsafe {
        let (c1, c2) = (c.add(16), c.add(16 * c_stride));
        let c3 = c2.add(16);
        if load {
            asm!(
                "tileloadd tmm0, [{c0} + {s}*1]",
                "tileloadd tmm1, [{c1} + {s}*1]",
                "tileloadd tmm2, [{c2} + {s}*1]",
                "tileloadd tmm3, [{c3} + {s}*1]",
                c0 = in(reg) c, c1 = in(reg) c1, c2 = in(reg) c2, c3 = in(reg) c3,
                s = in(reg) c_bytes, options(nostack, readonly),
            );
        } else {
            asm!(
                "tilezero tmm0",
                "tilezero tmm1",
                "tilezero tmm2",
                "tilezero tmm3",
                options(nostack, nomem)
            );
        }
        for q in 0..kp / 32 {
            asm!(
                "tileloadd tmm4, [{a0} + {sa}*1]",
                "tileloadd tmm5, [{a1} + {sa}*1]",
                "tileloadd tmm6, [{b0} + {sb}*1]",
                "tileloadd tmm7, [{b1} + {sb}*1]",
                "tdpbf16ps tmm0, tmm4, tmm6",
                "tdpbf16ps tmm1, tmm4, tmm7",
                "tdpbf16ps tmm2, tmm5, tmm6",
                "tdpbf16ps tmm3, tmm5, tmm7",
                a0 = in(reg) a0.add(q * 32), a1 = in(reg) a1.add(q * 32), sa = in(reg) a_bytes,
                b0 = in(reg) b0.add(q * 512), b1 = in(reg) b1.add(q * 512), sb = in(reg) 64usize,
                options(nostack, readonly),
            );
        }
        asm!(
            "tilestored [{c0} + {s}*1], tmm0",
            "tilestored [{c1} + {s}*1], tmm1",
            "tilestored [{c2} + {s}*1], tmm2",
            "tilestored [{c3} + {s}*1], tmm3",
            c0 = in(reg) c, c1 = in(reg) c1, c2 = in(reg) c2, c3 = in(reg) c3,
            s = in(reg) c_bytes, options(nostack),
        );
    }
}

/// The mask of the first `avail` of 16 lanes.
#[inline(always)]
fn mask16(avail: usize) -> __mmask16 {
    if avail >= 16 {
        0xffff
    } else {
        ((1u32 << avail) - 1) as u16
    }
}

/// Two rows of 16 floats (zero where masked) as 16 (r0[t], r1[t]) bf16 pairs.
///
/// # Safety
/// AVX-512 F/BW/BF16 present; the unmasked lanes of `p0` and `p1` are readable (masked lanes are
/// not touched: AVX-512 masked loads suppress faults).
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
unsafe fn pairs(p0: *const f32, m0: __mmask16, p1: *const f32, m1: __mmask16) -> __m512i {
    // SAFETY: the contract above.
    unsafe {
        let r0 = _mm512_maskz_loadu_ps(m0, p0);
        let r1 = _mm512_maskz_loadu_ps(m1, p1);
        let both: __m512i = std::mem::transmute(_mm512_cvtne2ps_pbh(r1, r0));
        let interleave = _mm512_set_epi16(
            31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24, 8, 23, 7, 22, 6, 21, 5, 20,
            4, 19, 3, 18, 2, 17, 1, 16, 0,
        );
        _mm512_permutexvar_epi16(interleave, both)
    }
}

/// 32 floats from `src` (the first `avail`, zeros after) as 32 bf16.
///
/// # Safety
/// AVX-512 F/BW/BF16 present; `src[..avail.min(32)]` readable.
#[inline]
#[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
unsafe fn convert32(src: *const f32, avail: usize) -> __m512i {
    // SAFETY: the contract above; masked-off lanes are not read.
    unsafe {
        let lo = _mm512_maskz_loadu_ps(mask16(avail), src);
        let hi = _mm512_maskz_loadu_ps(mask16(avail.saturating_sub(16)), src.wrapping_add(16));
        std::mem::transmute(_mm512_cvtne2ps_pbh(hi, lo))
    }
}

/// Rows `i0..i0 + rows.len() / kp` of `a'` (m x k) as bf16, padded with zeros to `kp` columns
/// (and zero rows past `m`).
///
/// # Safety
/// AVX-512 F/BW/BF16 present; `a.len() == m * k`; `rows.len()` a multiple of `32 * kp`, `kp` a
/// multiple of 32.
#[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
unsafe fn pack_a_rows(
    a: &[f32],
    a_t: bool,
    m: usize,
    k: usize,
    kp: usize,
    i0: usize,
    rows: &mut [u16],
) {
    let n_rows = rows.len() / kp;
    let base = a.as_ptr();
    // SAFETY (whole function): loads touch only unmasked lanes, which are inside `a`; stores and
    // scatters land inside `rows` (checked in the comments at each).
    unsafe {
        if !a_t {
            for r in 0..n_rows {
                let i = i0 + r;
                let dst = rows.as_mut_ptr().add(r * kp);
                for q in (0..kp).step_by(32) {
                    // Columns q.. of row i: k - q valid (none past row m).
                    let avail = if i < m { k.saturating_sub(q) } else { 0 };
                    let v = convert32(base.wrapping_add(i * k + q), avail);
                    // dst + q .. + 32 <= r * kp + kp: inside rows.
                    _mm512_storeu_si512(dst.add(q).cast(), v);
                }
            }
        } else {
            // a'(i, p) = a[p * m + i]: for 16 rows and a pair of columns (p, p + 1), two
            // contiguous loads, then one scatter of 16 pairs with a stride of one padded row.
            let lanes = _mm512_set_epi32(15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0);
            let offsets = _mm512_mullo_epi32(lanes, _mm512_set1_epi32((kp / 2) as i32));
            let dst = rows.as_mut_ptr().cast::<u32>();
            for rb in (0..n_rows).step_by(16) {
                let lane_mask = mask16(m.saturating_sub(i0 + rb));
                for pair in 0..kp / 2 {
                    let p = 2 * pair;
                    let m0 = if p < k { lane_mask } else { 0 };
                    let m1 = if p + 1 < k { lane_mask } else { 0 };
                    let v = pairs(
                        base.wrapping_add(p * m + i0 + rb),
                        m0,
                        base.wrapping_add((p + 1) * m + i0 + rb),
                        m1,
                    );
                    // Lane t goes to u32 (rb + t) * kp / 2 + pair < n_rows * kp / 2.
                    _mm512_i32scatter_epi32::<4>(dst.add(rb * kp / 2 + pair).cast(), offsets, v);
                }
            }
        }
    }
}

/// Column block `nb` (16 columns) of `b'` (k x n) in the VNNI layout: `kp / 2` rows of 16
/// (p even, p odd) bf16 pairs, zeros past `k` and `n`.
///
/// # Safety
/// AVX-512 F/BW/BF16 present; `b.len() == k * n`; `block.len() == 16 * kp`, `kp` a multiple of 32.
#[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
unsafe fn pack_b_block(
    b: &[f32],
    b_t: bool,
    k: usize,
    n: usize,
    kp: usize,
    nb: usize,
    block: &mut [u16],
) {
    let j0 = nb * 16;
    let base = b.as_ptr();
    let dst = block.as_mut_ptr().cast::<u32>();
    // SAFETY (whole function): as in pack_a_rows.
    unsafe {
        if !b_t {
            // b'(p, j) = b[p * n + j]: rows p and p + 1 give 16 pairs directly.
            let lane_mask = mask16(n.saturating_sub(j0));
            for pair in 0..kp / 2 {
                let p = 2 * pair;
                let m0 = if p < k { lane_mask } else { 0 };
                let m1 = if p + 1 < k { lane_mask } else { 0 };
                let v = pairs(
                    base.wrapping_add(p * n + j0),
                    m0,
                    base.wrapping_add((p + 1) * n + j0),
                    m1,
                );
                // u32 pair * 16 .. + 16 <= kp / 2 * 16: inside block.
                _mm512_storeu_si512(dst.add(pair * 16).cast(), v);
            }
        } else {
            // b'(p, j) = b[j * k + p]: column j is contiguous in p; 32 values make 16 pairs,
            // scattered down the block with a stride of 16 pairs.
            let lanes = _mm512_set_epi32(15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0);
            let offsets = _mm512_mullo_epi32(lanes, _mm512_set1_epi32(16));
            for jj in 0..16 {
                let j = j0 + jj;
                for q in (0..kp).step_by(32) {
                    let avail = if j < n { k.saturating_sub(q) } else { 0 };
                    let v = convert32(base.wrapping_add(j * k + q), avail);
                    // Lane t goes to u32 (q / 2 + t) * 16 + jj < kp / 2 * 16 (q <= kp - 32).
                    _mm512_i32scatter_epi32::<4>(dst.add(q / 2 * 16 + jj).cast(), offsets, v);
                }
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::gemm::tests::naive_f64 as naive;
    use super::*;

    /// AMX is a prerequisite where the CPU reports it (then only the kernel can refuse it).
    pub(crate) fn amx_prerequisite() -> crate::testing::Prerequisite {
        if cpu_has_amx() {
            crate::testing::Prerequisite::CiProvides
        } else {
            crate::testing::Prerequisite::Optional
        }
    }

    fn bf16_round(x: f32) -> f64 {
        let bits = x.to_bits();
        f64::from(f32::from_bits(
            (bits.wrapping_add(0x7fff + ((bits >> 16) & 1))) & 0xffff_0000,
        ))
    }

    #[test]
    fn products_equal_the_f64_product_of_the_rounded_operands() {
        let Some(tiles) = Tiles::get() else {
            crate::testing::skip("no AMX tiles here", amx_prerequisite());
            return;
        };
        // Edges in every dimension (not multiples of 16 or 32), all transposes, accumulate.
        for &(m, n, k) in &[(37, 29, 53), (64, 96, 139), (1, 1, 1), (100, 33, 1024)] {
            let a: Vec<f32> = (0..m * k)
                .map(|i| ((i * 7919 % 1000) as f32 / 500.0) - 1.0)
                .collect();
            let b: Vec<f32> = (0..k * n)
                .map(|i| ((i * 104_729 % 997) as f32 / 400.0) - 1.2)
                .collect();
            let (ar, br): (Vec<f32>, Vec<f32>) = (
                a.iter().map(|&x| bf16_round(x) as f32).collect(),
                b.iter().map(|&x| bf16_round(x) as f32).collect(),
            );
            for (a_t, b_t) in [(false, false), (true, false), (false, true), (true, true)] {
                let expected = naive(&ar, a_t, &br, b_t, m, n, k);
                let op = |values, t: bool| Operand {
                    values,
                    stored: if t {
                        Stored::Transposed
                    } else {
                        Stored::AsUsed
                    },
                };
                let dims = Dims { m, n, k };
                let mut c = vec![0.25f32; m * n];
                matmul_bf16(
                    tiles,
                    &mut c,
                    op(&a, a_t),
                    op(&b, b_t),
                    dims,
                    Output::Accumulate,
                );
                for (x, y) in c.iter().zip(&expected) {
                    // f32 sums of exact bf16 products: error of the summation only.
                    let tol = 1e-5 * (k as f64).sqrt() * (1.0 + y.abs());
                    assert!(
                        (f64::from(*x) - 0.25 - y).abs() < tol,
                        "{m}x{n}x{k} {a_t} {b_t}"
                    );
                }
                let mut c = vec![f32::NAN; m * n];
                matmul_bf16(
                    tiles,
                    &mut c,
                    op(&a, a_t),
                    op(&b, b_t),
                    dims,
                    Output::Overwrite,
                );
                assert!(
                    c.iter()
                        .zip(&expected)
                        .all(|(x, y)| (f64::from(*x) - y).abs() < 1e-3)
                );
            }
        }
    }
}
