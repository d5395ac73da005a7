//! How the library's enums read on the command line: their clap values and
//! help, kept here so the library types do not depend on clap.

use crate::core::{Effect, Method, Variant};
use crate::reference::{self, SamplerKind};
use crate::render::screen_space::SsQuality;
use clap::builder::PossibleValue;

/// `impl clap::ValueEnum` from a list of `variant => "name"` (with an
/// optional `: "help"`), in the order the help lists them.
macro_rules! value_enum {
    ($ty:ty { $($variant:expr => $name:literal $(: $help:literal)?),* $(,)? }) => {
        impl clap::ValueEnum for $ty {
            fn value_variants<'a>() -> &'a [Self] {
                &[$($variant),*]
            }

            fn to_possible_value(&self) -> Option<PossibleValue> {
                $(
                    if *self == $variant {
                        return Some(PossibleValue::new($name)$(.help($help))?);
                    }
                )*
                None
            }
        }
    };
}

value_enum!(Effect {
    Effect::Ao => "ao",
    Effect::Gi => "gi",
    Effect::Sss => "sss",
});

value_enum!(Variant {
    Variant::Ours => "ours": "f3D encoder-decoder + f2D gather (the paper's method)",
    Variant::TwoDOnly => "2d-only": "No encoder-decoder: f2D gathers the raw L0 attributes",
    Variant::ThreeDOnly => "3d-only": "f3D predicts per L0 point; splatted to the queries",
});

value_enum!(reference::Effect {
    reference::Effect::Ao => "ao": "Ambient occlusion (1 = unoccluded), in all three channels",
    reference::Effect::Gi => "gi": "Indirect irradiance E_indirect (W/m^2)",
    reference::Effect::Sss => "sss": "Radiance that travelled through the medium, W/(m^2 sr)",
    reference::Effect::Radiance => "radiance": "The full path-traced radiance image, W/(m^2 sr)",
});

value_enum!(SamplerKind {
    SamplerKind::Random => "random": "Independent uniform random numbers (PCG32)",
    SamplerKind::Sobol => "sobol": "Owen-scrambled Sobol (0,2)-sequence, a different scramble per point (randomised quasi-Monte Carlo: unbiased, lower variance)",
});

value_enum!(SsQuality {
    SsQuality::Paper => "paper": "The paper's settings: SSAO 16 directions x 32 steps; SSGI and SSSS over a 54x54 window with 45 samples per row (2,025 per pixel)",
    SsQuality::Fast => "fast": "About 8x cheaper: SSAO 8 x 8; SSGI 15x15 samples over the same window; SSSS 15 taps per direction",
});

/// `--method` of the frame commands: ours first (the default).
pub fn frame_method() -> impl clap::builder::TypedValueParser<Value = Method> {
    method_parser(
        [
            Method::Ours,
            Method::TwoDOnly,
            Method::ThreeDOnly,
            Method::Ss,
        ],
        None,
    )
}

/// `--methods` of the evaluation: in the report's order, screen space first.
pub fn eval_method() -> impl clap::builder::TypedValueParser<Value = Method> {
    method_parser(
        Method::ALL,
        Some("The screen-space baseline (SSAO, SSGI, SSSS) at the paper's settings"),
    )
}

/// A parser of `order`'s names (listed in that order in the help); `ss_help`
/// describes screen space.
fn method_parser(
    order: [Method; 4],
    ss_help: Option<&'static str>,
) -> impl clap::builder::TypedValueParser<Value = Method> {
    use clap::builder::TypedValueParser;
    let values = order.map(|m| {
        let v = PossibleValue::new(m.name());
        match (m, ss_help) {
            (Method::Ss, Some(h)) => v.help(h),
            _ => v,
        }
    });
    clap::builder::PossibleValuesParser::new(values)
        .map(|name| Method::from_name(&name).expect("a possible value"))
}
