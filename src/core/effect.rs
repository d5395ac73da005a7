//! The effects the networks learn and the network variants (the method
//! and its two ablations): the words every layer of the program shares.

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Effect {
    Ao,
    Gi,
    Sss,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// f3D encoder-decoder + f2D gather (the paper's method).
    Ours,
    /// No encoder-decoder: f2D gathers the raw L0 attributes.
    TwoDOnly,
    /// f3D predicts per L0 point; splatted to the queries.
    ThreeDOnly,
}

impl Effect {
    /// The 3D-only splat's value at a query with no L0 point in reach:
    /// the effect with no geometry nearby (AO: unoccluded; no indirect
    /// light, no subsurface light). Never NaN.
    pub fn empty_splat_value(self) -> f32 {
        match self {
            Effect::Ao => 1.0,
            Effect::Gi | Effect::Sss => 0.0,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Effect::Ao => "ao",
            Effect::Gi => "gi",
            Effect::Sss => "sss",
        }
    }

    /// Colour channels the single-channel network runs over.
    pub fn channels(self) -> usize {
        match self {
            Effect::Ao => 1,
            Effect::Gi | Effect::Sss => 3,
        }
    }

    /// Per-point input attributes of f3D, per channel: AO normal; GI normal,
    /// direct irradiance, albedo; SSS GI's + sigma_a, sigma_s, ior.
    pub fn point_inputs(self) -> usize {
        match self {
            Effect::Ao => 3,
            Effect::Gi => 5,
            Effect::Sss => 8,
        }
    }

    /// Per-query attributes concatenated in f2D: normal; SSS also the medium.
    pub fn query_inputs(self) -> usize {
        match self {
            Effect::Ao | Effect::Gi => 3,
            Effect::Sss => 6,
        }
    }
}

/// A shading method of an effect: a learned variant or the screen-space
/// baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    Ours,
    TwoDOnly,
    ThreeDOnly,
    /// The screen-space baseline (SSAO, SSGI, SSSS).
    Ss,
}

impl Method {
    /// Every method, in the order reports list them.
    pub const ALL: [Method; 4] = [
        Method::Ss,
        Method::TwoDOnly,
        Method::ThreeDOnly,
        Method::Ours,
    ];

    pub fn name(self) -> &'static str {
        match self.variant() {
            Some(v) => v.name(),
            None => "ss",
        }
    }

    /// The network variant; None for screen space.
    pub fn variant(self) -> Option<Variant> {
        match self {
            Method::Ours => Some(Variant::Ours),
            Method::TwoDOnly => Some(Variant::TwoDOnly),
            Method::ThreeDOnly => Some(Variant::ThreeDOnly),
            Method::Ss => None,
        }
    }

    /// The method of `name` (its [`Method::name`]).
    pub fn from_name(name: &str) -> Option<Method> {
        Method::ALL.into_iter().find(|m| m.name() == name)
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl Variant {
    pub fn name(self) -> &'static str {
        match self {
            Variant::Ours => "ours",
            Variant::TwoDOnly => "2d-only",
            Variant::ThreeDOnly => "3d-only",
        }
    }
}
