//! The layer table of f3D on the GPU: every MC convolution and every 1x1
//! Dense of `Encoder::forward` (src/net/model.rs), in its order, with the
//! column ranges of the per-level feature buffers that hold their inputs
//! and outputs.
//!
//! Feature buffers: one per level, row = point * colours + colour, a fixed
//! stride per level. A concatenation [a, b] is two adjacent column ranges
//! of one row, so it costs nothing; a range is reused once its value is dead.
//!
//! | level | stride | columns                                                   |
//! |-------|--------|-----------------------------------------------------------|
//! | L0    | 32     | c0 0..8, later u0 0..16; e0 16..32                         |
//! | L1    | 80     | u1 0..32; p1 32..48, c1 48..64 (e1 = 32..64); t1, later m1 64..80 |
//! | L2    | 160    | u2 0..64; p2 64..96, c2 96..128 (e2 = 64..128); t2, later m2 128..160 |
//! | L3    | 128    | p3, later e3 0..64; t3 64..128                            |
//!
//! (t = the Dense output that feeds a conv, u = the decoder's upsampled
//! features, so that [u, e] is one range.) The latent codes go to their own
//! buffer (stride nc), the one the per-pixel gather reads.

/// Which buffer a layer reads or writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Features {
    /// The f3D inputs of the L0 points (stride = point inputs).
    X0,
    /// The feature buffer of level L0..L3.
    Level(usize),
    /// The latent codes of L0 (stride = nc).
    Latent,
}

/// Row strides (floats) of the level feature buffers.
pub const LEVEL_STRIDES: [u32; 4] = [32, 80, 160, 128];

/// One MC convolution + LeakyReLU, written to its output level's buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvSpec {
    pub name: &'static str,
    pub in_level: usize,
    pub out_level: usize,
    /// Index into `NetConfig::conv_radii`; None: conv0 (conv0_factor * r0).
    pub radius: Option<usize>,
    pub full: bool,
    pub c_in: u32,
    pub c_out: u32,
    pub input: Features,
    pub in_col: u32,
    pub out_col: u32,
}

/// A 1x1 Dense (BN folded) + LeakyReLU over the rows of one level:
/// columns in_col..in_col + d_in of the level's buffer -> `out`.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseSpec {
    pub name: &'static str,
    pub level: usize,
    pub in_col: u32,
    pub d_in: u32,
    pub d_out: u32,
    pub out: Features,
    pub out_col: u32,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    Conv(ConvSpec),
    Dense(DenseSpec),
}

#[allow(clippy::too_many_arguments)]
fn conv(
    name: &'static str,
    (in_level, out_level): (usize, usize),
    radius: Option<usize>,
    full: bool,
    (c_in, c_out): (u32, u32),
    (input, in_col): (Features, u32),
    out_col: u32,
) -> Step {
    Step::Conv(ConvSpec {
        name,
        in_level,
        out_level,
        radius,
        full,
        c_in,
        c_out,
        input,
        in_col,
        out_col,
    })
}

/// A depthwise MC convolution (one kernel per input channel) with the
/// `radius`-th conv radius.
fn depthwise(
    name: &'static str,
    levels: (usize, usize),
    radius: usize,
    channels: (u32, u32),
    input: (Features, u32),
    out_col: u32,
) -> Step {
    conv(name, levels, Some(radius), false, channels, input, out_col)
}

fn dense(
    name: &'static str,
    level: usize,
    (in_col, d_in): (u32, u32),
    d_out: u32,
    (out, out_col): (Features, u32),
) -> Step {
    Step::Dense(DenseSpec {
        name,
        level,
        in_col,
        d_in,
        d_out,
        out,
        out_col,
    })
}

/// The encoder-decoder for `fin` point inputs and `latent` output channels,
/// in the order of `Encoder::forward` (the convs in the order of
/// `NetGeometry::from_hierarchy`'s specs).
pub fn encoder(fin: u32, latent: u32) -> Vec<Step> {
    use Features::{Latent, Level, X0};
    vec![
        // c0 = lrelu(conv0(x0)); e0 = d0(c0)
        conv("f3d.conv0", (0, 0), None, true, (fin, 8), (X0, 0), 0),
        dense("f3d.d0", 0, (0, 8), 16, (Level(0), 16)),
        // p1 = lrelu(pool01(e0)); c1 = lrelu(conv1(d1(p1)))
        depthwise("f3d.pool01", (0, 1), 0, (16, 16), (Level(0), 16), 32),
        dense("f3d.d1", 1, (32, 16), 16, (Level(1), 64)),
        depthwise("f3d.conv1", (1, 1), 1, (16, 16), (Level(1), 64), 48),
        // p2 = lrelu(pool12(e1)); c2 = lrelu(conv2(d2(p2)))
        depthwise("f3d.pool12", (1, 2), 2, (32, 32), (Level(1), 32), 64),
        dense("f3d.d2", 2, (64, 32), 32, (Level(2), 128)),
        depthwise("f3d.conv2", (2, 2), 3, (32, 32), (Level(2), 128), 96),
        // p3 = lrelu(pool23(e2)); e3 = lrelu(conv3(d3(p3)))
        depthwise("f3d.pool23", (2, 3), 4, (64, 64), (Level(2), 64), 0),
        dense("f3d.d3", 3, (0, 64), 64, (Level(3), 64)),
        depthwise("f3d.conv3", (3, 3), 5, (64, 64), (Level(3), 64), 0),
        // u2 = lrelu(up32(e3)); m2 = dense([u2, e2])
        depthwise("f3d.up32", (3, 2), 6, (64, 64), (Level(3), 0), 0),
        dense("f3d.m2", 2, (0, 128), 32, (Level(2), 128)),
        // u1 = lrelu(up21(m2)); m1 = dense([u1, e1])
        depthwise("f3d.up21", (2, 1), 7, (32, 32), (Level(2), 128), 0),
        dense("f3d.m1", 1, (0, 64), 16, (Level(1), 64)),
        // u0 = lrelu(up10(m1)); latent = m0([u0, e0])
        depthwise("f3d.up10", (1, 0), 8, (16, 16), (Level(1), 64), 0),
        dense("f3d.m0", 0, (0, 32), latent, (Latent, 0)),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn range(name: &str, n: u32) -> Vec<String> {
        (0..n).map(|i| format!("{name}[{i}]")).collect()
    }

    fn cat(parts: &[Vec<String>]) -> Vec<String> {
        parts.concat()
    }

    /// Runs the table symbolically (each cell holds the name of the value
    /// last written there) and checks that every layer reads exactly the
    /// values `Encoder::forward` feeds it, that every write stays inside its
    /// buffer, and that no conv overwrites what it reads from its
    /// neighbours' rows.
    #[test]
    fn the_table_computes_encoder_forward() {
        let (fin, nc) = (5, 8);
        let steps = encoder(fin, nc);
        let stride = |f: Features| match f {
            Features::X0 => fin,
            Features::Level(l) => LEVEL_STRIDES[l],
            Features::Latent => nc,
        };
        let mut cells: HashMap<(Features, u32), String> = HashMap::new();
        for (c, v) in range("x0", fin).into_iter().enumerate() {
            cells.insert((Features::X0, c as u32), v);
        }
        let read = |cells: &HashMap<(Features, u32), String>, f: Features, col: u32, n: u32| {
            (col..col + n)
                .map(|c| cells.get(&(f, c)).cloned().unwrap_or_else(|| "?".into()))
                .collect::<Vec<_>>()
        };
        let expected: Vec<Vec<String>> = vec![
            range("x0", fin),
            range("f3d.conv0", 8),
            range("f3d.d0", 16),
            range("f3d.pool01", 16),
            range("f3d.d1", 16),
            cat(&[range("f3d.pool01", 16), range("f3d.conv1", 16)]),
            range("f3d.pool12", 32),
            range("f3d.d2", 32),
            cat(&[range("f3d.pool12", 32), range("f3d.conv2", 32)]),
            range("f3d.pool23", 64),
            range("f3d.d3", 64),
            range("f3d.conv3", 64),
            cat(&[
                range("f3d.up32", 64),
                range("f3d.pool12", 32),
                range("f3d.conv2", 32),
            ]),
            range("f3d.m2", 32),
            cat(&[
                range("f3d.up21", 32),
                range("f3d.pool01", 16),
                range("f3d.conv1", 16),
            ]),
            range("f3d.m1", 16),
            cat(&[range("f3d.up10", 16), range("f3d.d0", 16)]),
        ];
        assert_eq!(steps.len(), expected.len());
        for (step, want) in steps.iter().zip(&expected) {
            let (name, got, out, out_col, n) = match step {
                Step::Conv(c) => {
                    let out = Features::Level(c.out_level);
                    if c.input == out {
                        assert!(
                            c.out_col + c.c_out <= c.in_col || c.out_col >= c.in_col + c.c_in,
                            "{} overwrites its neighbours' inputs",
                            c.name
                        );
                    }
                    (
                        c.name,
                        read(&cells, c.input, c.in_col, c.c_in),
                        out,
                        c.out_col,
                        c.c_out,
                    )
                }
                Step::Dense(d) => {
                    let f = Features::Level(d.level);
                    (
                        d.name,
                        read(&cells, f, d.in_col, d.d_in),
                        d.out,
                        d.out_col,
                        d.d_out,
                    )
                }
            };
            assert_eq!(&got, want, "inputs of {name}");
            assert!(out_col + n <= stride(out), "{name} writes past its row");
            for (i, v) in range(name, n).into_iter().enumerate() {
                cells.insert((out, out_col + i as u32), v);
            }
        }
        assert_eq!(read(&cells, Features::Latent, 0, nc), range("f3d.m0", nc));
    }
}
