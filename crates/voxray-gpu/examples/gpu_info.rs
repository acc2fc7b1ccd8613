//! Lists the GPU adapters and which one each choice would use (what `voxray info --gpu` prints).
//!
//! ```text
//! cargo run -p voxray-gpu --release --example gpu_info
//! ```

use voxray_gpu::{adapters, AdapterChoice};

fn main() {
    let list = adapters();
    if list.is_empty() {
        println!("no GPU adapters (auto renders on the CPU)");
    }
    for (n, a) in list.iter().enumerate() {
        println!(
            "[{n}] {} ({}, {}{}), driver {}, max 3D texture {}, max storage binding {} MiB",
            a.name,
            a.backend,
            a.device_type,
            if a.is_software { ", software" } else { "" },
            a.driver,
            a.max_texture_dimension_3d,
            a.max_storage_buffer_binding_size >> 20
        );
    }
    for choice in [AdapterChoice::Auto, AdapterChoice::Software, AdapterChoice::Any] {
        match choice.pick(&list) {
            Some(n) => println!("{choice:?}: [{n}] {}", list[n].name),
            None if choice == AdapterChoice::Auto => println!("{choice:?}: the CPU engine (no hardware GPU)"),
            None => println!("{choice:?}: none"),
        }
    }
}
