//! The manifest crate read against lintel's own services: the shipped
//! manifests, problems with file, line and field, and a parser that never
//! panics. They live beside the catalogue (the manifest crate knows no
//! service of its own, and cannot depend on the services).

mod graph;
mod never_panics;
mod problems;

mod common {
    use crate::launch::services::CATALOGUE;
    use manifest::{Catalogue, ServiceInfo};

    /// lintel's services, as they declare themselves.
    pub const LINTEL: Catalogue = CATALOGUE;

    /// The declaration of one of lintel's services.
    pub fn service(name: &str) -> &'static ServiceInfo {
        LINTEL
            .service(name)
            .unwrap_or_else(|| panic!("no service {name}"))
    }
}
