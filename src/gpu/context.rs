//! Instance, physical-device choice, logical device with one queue, and the
//! allocator. Created once; everything else borrows it.

use super::budget::{self, MemoryBudget};
use super::debug::messenger_callback;
use super::{GpuError, GpuResult, VkContext};
use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};
use raw_window_handle::{RawDisplayHandle, RawWindowHandle};
use std::ffi::{c_char, CStr, CString};
use std::mem::ManuallyDrop;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// Whether validation layers were asked for (`DEEPLIGHT_VALIDATION=1`): then
/// a missing layer is an error and any validation error fails the command.
pub fn validation_requested() -> bool {
    std::env::var("DEEPLIGHT_VALIDATION").is_ok_and(|v| v == "1" || v == "true")
}

/// Debug builds validate by default when the layer is installed;
/// `DEEPLIGHT_VALIDATION=0` turns it off.
fn validation_by_default() -> bool {
    cfg!(debug_assertions)
        && !std::env::var("DEEPLIGHT_VALIDATION").is_ok_and(|v| v == "0" || v == "false")
}

/// What the chosen device can do beyond core Vulkan 1.3.
#[derive(Debug, Clone, Copy, Default)]
pub struct Capabilities {
    pub ray_query: bool,
    pub timestamp_period_ns: f32,
    pub timestamps: bool,
    pub max_storage_buffer_range: u32,
    pub subgroup_size: u32,
}

/// A window surface owned by the context (created before the device so the
/// chosen queue can present to it).
pub struct Surface {
    pub loader: ash::khr::surface::Instance,
    pub surface: vk::SurfaceKHR,
}

pub struct Context {
    pub entry: ash::Entry,
    pub instance: ash::Instance,
    debug_utils: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    debug_device: Option<ash::ext::debug_utils::Device>,
    pub surface: Option<Surface>,
    pub physical_device: vk::PhysicalDevice,
    pub device_name: String,
    pub device_type: vk::PhysicalDeviceType,
    pub device: ash::Device,
    pub queue: vk::Queue,
    pub queue_family: u32,
    pub capabilities: Capabilities,
    pub allocator: ManuallyDrop<Arc<Mutex<Allocator>>>,
    /// What [`Buffer`](super::Buffer) and [`Image`](super::Image) may
    /// allocate in all; checked before each allocation.
    pub memory_budget: MemoryBudget,
    /// Bytes allocated through this context's buffers and images.
    pub(crate) allocated: AtomicU64,
    /// Pool for one-shot uploads and the frame's command buffers.
    pub command_pool: vk::CommandPool,
    /// Every pipeline is created through it; loaded from and saved to the
    /// user's cache directory ([`pipeline_cache_path`]).
    pub pipeline_cache: vk::PipelineCache,
    /// Pipelines created so far (the viewer's "compiling shaders k/n").
    pipelines_created: AtomicU32,
    /// Count pipelines without compiling them (null handles; the shader
    /// warm-up's first walk, which learns n).
    skip_compile: AtomicBool,
}

/// The pipeline cache file of a device: `$DEEPLIGHT_CACHE_DIR`, else
/// `$XDG_CACHE_HOME/deeplight`, else `~/.cache/deeplight`, one file per
/// pipeline-cache UUID (driver build).
pub fn pipeline_cache_path(uuid: &[u8; 16]) -> Option<std::path::PathBuf> {
    let dir = match std::env::var_os("DEEPLIGHT_CACHE_DIR") {
        Some(d) if !d.is_empty() => std::path::PathBuf::from(d),
        _ => match std::env::var_os("XDG_CACHE_HOME") {
            Some(d) if !d.is_empty() => std::path::PathBuf::from(d).join("deeplight"),
            _ => std::path::PathBuf::from(std::env::var_os("HOME")?)
                .join(".cache")
                .join("deeplight"),
        },
    };
    let hex: String = uuid.iter().map(|b| format!("{b:02x}")).collect();
    Some(dir.join(format!("pipelines-{hex}.bin")))
}

/// Cache data from a file, if its header is this device's (a file from
/// another driver or device is ignored, as the spec asks).
fn compatible_cache_data(data: Vec<u8>, props: &vk::PhysicalDeviceProperties) -> Option<Vec<u8>> {
    let word = |i: usize| Some(u32::from_le_bytes(data.get(i..i + 4)?.try_into().ok()?));
    let ok = word(0)? >= 32
        && word(4)? == 1
        && word(8)? == props.vendor_id
        && word(12)? == props.device_id
        && data.get(16..32)? == props.pipeline_cache_uuid;
    ok.then_some(data)
}

impl Context {
    /// Headless context (no window system).
    pub fn headless() -> GpuResult<Context> {
        Self::new(None)
    }

    /// `window`: the display and window handles when presenting to a window.
    pub fn new(window: Option<(RawDisplayHandle, RawWindowHandle)>) -> GpuResult<Context> {
        // A bad limit is refused before anything is created.
        let memory_limit = budget::limit_from_env().map_err(GpuError::Other)?;
        let entry = unsafe { ash::Entry::load() }.map_err(|e| GpuError::NoLoader(e.to_string()))?;
        let validation = validation_requested();

        let available_layers = unsafe { entry.enumerate_instance_layer_properties() }
            .vk("vkEnumerateInstanceLayerProperties")?;
        let has_validation = available_layers
            .iter()
            .any(|l| l.layer_name_as_c_str().ok() == Some(VALIDATION_LAYER));
        if validation && !has_validation {
            return Err(GpuError::NoValidationLayer);
        }
        let validation = validation || (has_validation && validation_by_default());
        let available_exts = unsafe { entry.enumerate_instance_extension_properties(None) }
            .vk("vkEnumerateInstanceExtensionProperties")?;
        let has_ext = |name: &CStr| {
            available_exts
                .iter()
                .any(|e| e.extension_name_as_c_str().ok() == Some(name))
        };
        let debug_utils_available = has_ext(ash::ext::debug_utils::NAME);

        let mut extensions: Vec<*const c_char> = Vec::new();
        if let Some((display, _)) = window {
            let required = ash_window::enumerate_required_extensions(display)
                .vk("ash_window::enumerate_required_extensions")?;
            extensions.extend_from_slice(required);
        }
        if debug_utils_available {
            extensions.push(ash::ext::debug_utils::NAME.as_ptr());
        }
        let layers: Vec<*const c_char> = if validation {
            vec![VALIDATION_LAYER.as_ptr()]
        } else {
            vec![]
        };

        let app_name = CString::new("deeplight").unwrap();
        let app_info = vk::ApplicationInfo::default()
            .application_name(&app_name)
            .application_version(vk::make_api_version(0, 0, 1, 0))
            .engine_name(&app_name)
            .api_version(vk::API_VERSION_1_3);
        let mut messenger_info = vk::DebugUtilsMessengerCreateInfoEXT::default()
            .message_severity(
                vk::DebugUtilsMessageSeverityFlagsEXT::ERROR
                    | vk::DebugUtilsMessageSeverityFlagsEXT::WARNING,
            )
            .message_type(
                vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                    | vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                    | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
            )
            .pfn_user_callback(Some(messenger_callback));
        let mut instance_info = vk::InstanceCreateInfo::default()
            .application_info(&app_info)
            .enabled_extension_names(&extensions)
            .enabled_layer_names(&layers);
        if validation && debug_utils_available {
            // Also catches errors in vkCreateInstance / vkDestroyInstance.
            instance_info = instance_info.push_next(&mut messenger_info);
        }
        let instance =
            unsafe { entry.create_instance(&instance_info, None) }.map_err(|e| match e {
                vk::Result::ERROR_INCOMPATIBLE_DRIVER => GpuError::NoDriver(format!("{e}")),
                other => GpuError::Vk {
                    call: "vkCreateInstance",
                    result: other,
                },
            })?;

        let debug_utils = if validation && debug_utils_available {
            let loader = ash::ext::debug_utils::Instance::new(&entry, &instance);
            let messenger = unsafe { loader.create_debug_utils_messenger(&messenger_info, None) }
                .vk("vkCreateDebugUtilsMessengerEXT")?;
            Some((loader, messenger))
        } else {
            None
        };

        let surface = match window {
            Some((display, window)) => {
                let surface =
                    unsafe { ash_window::create_surface(&entry, &instance, display, window, None) }
                        .vk("vkCreateSurfaceKHR")?;
                Some(Surface {
                    loader: ash::khr::surface::Instance::new(&entry, &instance),
                    surface,
                })
            }
            None => None,
        };

        let chosen = choose_device(&instance, surface.as_ref());
        let (physical_device, queue_family) = match chosen {
            Ok(c) => c,
            Err(e) => {
                // Tear down what exists so no validation error is reported for leaks.
                unsafe {
                    if let Some(s) = &surface {
                        s.loader.destroy_surface(s.surface, None);
                    }
                    if let Some((loader, messenger)) = &debug_utils {
                        loader.destroy_debug_utils_messenger(*messenger, None);
                    }
                    instance.destroy_instance(None);
                }
                return Err(e);
            }
        };
        let props = unsafe { instance.get_physical_device_properties(physical_device) };
        let device_name = props
            .device_name_as_c_str()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();

        let device_exts =
            unsafe { instance.enumerate_device_extension_properties(physical_device) }
                .vk("vkEnumerateDeviceExtensionProperties")?;
        let device_has = |name: &CStr| {
            device_exts
                .iter()
                .any(|e| e.extension_name_as_c_str().ok() == Some(name))
        };
        let mut enabled_device_exts: Vec<*const c_char> = Vec::new();
        if surface.is_some() {
            enabled_device_exts.push(ash::khr::swapchain::NAME.as_ptr());
        }
        // Ray queries are optional: used only behind this capability flag.
        let ray_query = device_has(ash::khr::ray_query::NAME)
            && device_has(ash::khr::acceleration_structure::NAME)
            && device_has(ash::khr::deferred_host_operations::NAME);

        let mut features13 = vk::PhysicalDeviceVulkan13Features::default()
            .dynamic_rendering(true)
            .synchronization2(true)
            .maintenance4(true);
        let mut features12 = vk::PhysicalDeviceVulkan12Features::default().host_query_reset(true);
        let priorities = [1.0f32];
        let queue_info = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(queue_family)
            .queue_priorities(&priorities)];
        let device_info = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queue_info)
            .enabled_extension_names(&enabled_device_exts)
            .push_next(&mut features13)
            .push_next(&mut features12);
        let device = unsafe { instance.create_device(physical_device, &device_info, None) }
            .vk("vkCreateDevice")?;
        let memory_budget = budget::query(
            &instance,
            physical_device,
            device_has(ash::ext::memory_budget::NAME),
            props.device_type == vk::PhysicalDeviceType::CPU,
            memory_limit,
        );
        let queue = unsafe { device.get_device_queue(queue_family, 0) };

        let queue_props =
            unsafe { instance.get_physical_device_queue_family_properties(physical_device) };
        let mut subgroup = vk::PhysicalDeviceSubgroupProperties::default();
        let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut subgroup);
        unsafe { instance.get_physical_device_properties2(physical_device, &mut props2) };
        let capabilities = Capabilities {
            ray_query,
            timestamp_period_ns: props.limits.timestamp_period,
            timestamps: props.limits.timestamp_compute_and_graphics == vk::TRUE
                && queue_props[queue_family as usize].timestamp_valid_bits > 0,
            max_storage_buffer_range: props.limits.max_storage_buffer_range,
            subgroup_size: subgroup.subgroup_size,
        };

        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.clone(),
            device: device.clone(),
            physical_device,
            debug_settings: Default::default(),
            buffer_device_address: false,
            allocation_sizes: Default::default(),
        })
        .map_err(|source| GpuError::Alloc {
            name: "allocator".into(),
            size: 0,
            source,
        })?;

        let command_pool = unsafe {
            device.create_command_pool(
                &vk::CommandPoolCreateInfo::default()
                    .queue_family_index(queue_family)
                    .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER),
                None,
            )
        }
        .vk("vkCreateCommandPool")?;

        let debug_device =
            debug_utils_available.then(|| ash::ext::debug_utils::Device::new(&instance, &device));

        let cache_file = pipeline_cache_path(&props.pipeline_cache_uuid);
        let initial = cache_file
            .as_ref()
            .and_then(|f| std::fs::read(f).ok())
            .and_then(|d| compatible_cache_data(d, &props))
            .unwrap_or_default();
        let pipeline_cache = unsafe {
            device.create_pipeline_cache(
                &vk::PipelineCacheCreateInfo::default().initial_data(&initial),
                None,
            )
        }
        .or_else(|_| unsafe {
            // A file the driver rejects anyway: start empty.
            device.create_pipeline_cache(&vk::PipelineCacheCreateInfo::default(), None)
        })
        .vk("vkCreatePipelineCache")?;
        Ok(Context {
            pipeline_cache,
            pipelines_created: AtomicU32::new(0),
            skip_compile: AtomicBool::new(false),
            entry,
            instance,
            debug_utils,
            debug_device,
            surface,
            physical_device,
            device_name,
            device_type: props.device_type,
            device,
            queue,
            queue_family,
            capabilities,
            allocator: ManuallyDrop::new(Arc::new(Mutex::new(allocator))),
            memory_budget,
            allocated: AtomicU64::new(0),
            command_pool,
        })
    }

    /// Gives a Vulkan object a name; it appears in validation messages and
    /// capture tools. A no-op without VK_EXT_debug_utils.
    pub fn set_name<H: vk::Handle + Copy>(&self, handle: H, name: &str) {
        if handle.as_raw() == 0 {
            // A pipeline not compiled (see `set_skip_compile`).
            return;
        }
        if let Some(debug) = &self.debug_device {
            let name = CString::new(name.replace('\0', " ")).unwrap_or_default();
            let info = vk::DebugUtilsObjectNameInfoEXT::default()
                .object_handle(handle)
                .object_name(&name);
            unsafe {
                let _ = debug.set_debug_utils_object_name(&info);
            }
        }
    }

    /// Counts a pipeline and creates it with `create` (given the device
    /// and the context's pipeline cache), unless `skip_compile` is on (a
    /// null handle then).
    pub fn create_pipeline(
        &self,
        create: impl FnOnce(
            &ash::Device,
            vk::PipelineCache,
        ) -> Result<Vec<vk::Pipeline>, (Vec<vk::Pipeline>, vk::Result)>,
    ) -> Result<vk::Pipeline, vk::Result> {
        self.pipelines_created.fetch_add(1, Ordering::SeqCst);
        if self.skip_compile.load(Ordering::SeqCst) {
            return Ok(vk::Pipeline::null());
        }
        create(&self.device, self.pipeline_cache)
            .map(|p| p[0])
            .map_err(|(_, e)| e)
    }

    /// Pipelines created (or counted) through this context so far.
    pub fn pipelines_created(&self) -> u32 {
        self.pipelines_created.load(Ordering::SeqCst)
    }

    /// On: pipeline creation only counts (null pipelines that must never be
    /// bound); for learning how many pipelines a set of passes makes.
    pub fn set_skip_compile(&self, on: bool) {
        self.skip_compile.store(on, Ordering::SeqCst);
    }

    /// Writes the pipeline cache to the user's cache directory
    /// (atomically); a failure only costs the next start its compiles.
    pub fn save_pipeline_cache(&self) -> anyhow::Result<std::path::PathBuf> {
        let props = unsafe {
            self.instance
                .get_physical_device_properties(self.physical_device)
        };
        let path = pipeline_cache_path(&props.pipeline_cache_uuid)
            .ok_or_else(|| anyhow::anyhow!("no cache directory (HOME is not set)"))?;
        let data = unsafe { self.device.get_pipeline_cache_data(self.pipeline_cache) }
            .map_err(|e| anyhow::anyhow!("vkGetPipelineCacheData: {e}"))?;
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("{}: {e}", dir.display()))?;
        }
        crate::util::atomic_write(&path, |tmp| Ok(std::fs::write(tmp, &data)?))?;
        Ok(path)
    }

    pub fn wait_idle(&self) {
        unsafe {
            let _ = self.device.device_wait_idle();
        }
    }

    /// Bytes allocated through this context's buffers and images now.
    pub fn allocated_bytes(&self) -> u64 {
        self.allocated.load(Ordering::SeqCst)
    }

    pub fn is_cpu_device(&self) -> bool {
        self.device_type == vk::PhysicalDeviceType::CPU
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        unsafe {
            let _ = self.device.device_wait_idle();
            self.device.destroy_command_pool(self.command_pool, None);
            self.device
                .destroy_pipeline_cache(self.pipeline_cache, None);
            // The allocator must go before the device it allocates from.
            ManuallyDrop::drop(&mut self.allocator);
            self.device.destroy_device(None);
            if let Some(s) = &self.surface {
                s.loader.destroy_surface(s.surface, None);
            }
            if let Some((loader, messenger)) = &self.debug_utils {
                loader.destroy_debug_utils_messenger(*messenger, None);
            }
            self.instance.destroy_instance(None);
        }
    }
}

/// A discrete or integrated GPU first, CPU implementations (lavapipe) last;
/// `DEEPLIGHT_DEVICE=<substring>` picks by name instead.
fn choose_device(
    instance: &ash::Instance,
    surface: Option<&Surface>,
) -> GpuResult<(vk::PhysicalDevice, u32)> {
    let devices = unsafe { instance.enumerate_physical_devices() }
        .map_err(|e| GpuError::NoDriver(format!("vkEnumeratePhysicalDevices: {e}")))?;
    if devices.is_empty() {
        return Err(GpuError::NoDriver(
            "the loader found no physical device".into(),
        ));
    }
    let wanted = std::env::var("DEEPLIGHT_DEVICE")
        .ok()
        .filter(|s| !s.is_empty());
    let mut candidates = Vec::new();
    let mut rejected = Vec::new();
    for &pd in &devices {
        let props = unsafe { instance.get_physical_device_properties(pd) };
        let name = props
            .device_name_as_c_str()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        if vk::api_version_major(props.api_version) < 1
            || (vk::api_version_major(props.api_version) == 1
                && vk::api_version_minor(props.api_version) < 3)
        {
            rejected.push(format!(
                "{name}: Vulkan {}.{} < 1.3",
                vk::api_version_major(props.api_version),
                vk::api_version_minor(props.api_version)
            ));
            continue;
        }
        let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
        let family = families.iter().enumerate().position(|(i, f)| {
            let flags_ok = f
                .queue_flags
                .contains(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE);
            let present_ok = surface.is_none_or(|s| unsafe {
                s.loader
                    .get_physical_device_surface_support(pd, i as u32, s.surface)
                    .unwrap_or(false)
            });
            flags_ok && present_ok
        });
        let Some(family) = family else {
            rejected.push(format!(
                "{name}: no graphics+compute queue that can present"
            ));
            continue;
        };
        let rank = match props.device_type {
            vk::PhysicalDeviceType::DISCRETE_GPU => 0,
            vk::PhysicalDeviceType::INTEGRATED_GPU => 1,
            vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
            vk::PhysicalDeviceType::CPU => 4,
            _ => 3,
        };
        candidates.push((rank, name, pd, family as u32));
    }
    if let Some(wanted) = &wanted {
        let lower = wanted.to_lowercase();
        return candidates
            .iter()
            .find(|c| c.1.to_lowercase().contains(&lower))
            .map(|c| (c.2, c.3))
            .ok_or_else(|| {
                GpuError::NoDevice(format!(
                    "DEEPLIGHT_DEVICE={wanted:?} matches none of the usable devices [{}]",
                    candidates
                        .iter()
                        .map(|c| c.1.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            });
    }
    candidates.sort_by_key(|c| c.0);
    candidates.first().map(|c| (c.2, c.3)).ok_or_else(|| {
        GpuError::NoDevice(format!(
            "none of the devices supports Vulkan 1.3 with a graphics+compute queue ({}). \
             Install Mesa 25's lavapipe (mesa-vulkan-drivers from bookworm-backports)",
            rejected.join("; ")
        ))
    })
}
