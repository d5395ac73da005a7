//! GPU data layouts as data: (member, byte offset, byte size) lists taken
//! from the Rust structs themselves, so tests/gpu_layouts.rs can check each
//! one against the GLSL that mirrors it.

/// (member, byte offset, byte size) of each member, in order.
pub type Layout = Vec<(&'static str, usize, usize)>;

/// The [`Layout`] of `$ty`, each member named with its type: `offset_of!`
/// and `size_of` make a misspelt member or a wrong type a compile error.
#[macro_export]
macro_rules! gpu_layout {
    ($ty:ty { $($name:ident : $field:ty),* $(,)? }) => {
        vec![$((stringify!($name), std::mem::offset_of!($ty, $name), std::mem::size_of::<$field>())),*]
    };
}

/// A push-constant block: the Rust struct a pass pushes and the shaders
/// (files in shaders-glsl/) whose `layout(push_constant)` block it fills.
pub struct PushConstantBlock {
    /// The Rust type, for messages.
    pub rust: &'static str,
    pub shaders: &'static [&'static str],
    pub size: usize,
    pub members: Layout,
}

/// A struct defined with [`gpu_struct!`]: its member layout.
pub trait GpuStruct {
    fn layout() -> Layout;
}

impl PushConstantBlock {
    /// The block `T` fills in `shaders`.
    pub fn of<T: GpuStruct>(shaders: &'static [&'static str]) -> Self {
        Self::raw::<T>(shaders, T::layout())
    }

    /// A block pushed from a type that is not a [`gpu_struct!`] (a matrix).
    pub fn raw<T>(shaders: &'static [&'static str], members: Layout) -> Self {
        PushConstantBlock {
            rust: std::any::type_name::<T>(),
            shaders,
            size: std::mem::size_of::<T>(),
            members,
        }
    }
}

/// The specialisation constants of one shader: field i of the Rust struct
/// is `constant_id = i` (4-byte words).
pub struct SpecConstantBlock {
    /// The Rust type, for messages.
    pub rust: &'static str,
    pub shader: &'static str,
    pub size: usize,
    pub members: Layout,
}

impl SpecConstantBlock {
    /// The constants `T` sets in `shader`.
    pub fn of<T: GpuStruct>(shader: &'static str) -> Self {
        SpecConstantBlock {
            rust: std::any::type_name::<T>(),
            shader,
            size: std::mem::size_of::<T>(),
            members: T::layout(),
        }
    }
}

/// A struct of specialisation constants as the words
/// [`crate::gpu::ComputePipeline::specialised`] takes.
pub fn spec_words<T: bytemuck::Pod>(constants: &T) -> &[u32] {
    bytemuck::cast_slice(bytemuck::bytes_of(constants))
}

/// Defines a `#[repr(C)]` Pod struct shared with GLSL together with its
/// [`Layout`] (`Type::layout()`), so the member list is written once.
#[macro_export]
macro_rules! gpu_struct {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            $($(#[$fmeta:meta])* $fvis:vis $field:ident : $ty:ty),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
        $vis struct $name {
            $($(#[$fmeta])* $fvis $field: $ty),*
        }

        impl $crate::gpu::layout::GpuStruct for $name {
            fn layout() -> $crate::gpu::Layout {
                $crate::gpu_layout!($name { $($field: $ty),* })
            }
        }
    };
}
