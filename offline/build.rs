//! Generates the ONNX protobuf types for the export (src/export/onnx.rs) from the vendored
//! `proto/onnx.proto` with prost-build, with protox as the protobuf compiler, so building needs no
//! `protoc`; a schema that does not compile fails the build, naming the error. Only with the
//! `export` feature (the default): without it nothing is generated.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    #[cfg(feature = "export")]
    onnx_types();
}

/// `$OUT_DIR/onnx.rs`: prost types of `package onnx`.
#[cfg(feature = "export")]
fn onnx_types() {
    println!("cargo:rerun-if-changed=proto/onnx.proto");
    let generated = protox::compile(["onnx.proto"], ["proto"])
        .map_err(|e| e.to_string())
        .and_then(|fds| {
            prost_build::Config::new()
                .compile_fds(fds)
                .map_err(|e| e.to_string())
        });
    if let Err(e) = generated {
        panic!("generating the ONNX types from proto/onnx.proto: {e}");
    }
}
