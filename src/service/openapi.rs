//! The OpenAPI document of the API, generated from the route declarations
//! ([`super::routes::api_router`]) and committed as `openapi/openapi.json`; a test regenerates
//! it and fails on any difference.

use super::error::Problem;
use super::job::{
    BranchingPoint, Extraction, Histogram, JobDocument, JobFailure, JobInput, JobLinks, JobStatus,
    Quality, QualitySummary, ScaledJacobianStats, SkeletonDocument, StageQuality, StageTiming,
    SurfaceDistance, SurfaceInput,
};
use super::routes::meshes::FormatName;
use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::{Modify, OpenApi};

/// The document's fixed parts; paths come from the routes.
#[derive(OpenApi)]
#[openapi(
    info(
        title = "tubehex",
        description = "Pure hexahedral meshes of tubular shapes from their curve skeleton or \
            their boundary surface, as asynchronous jobs. POST a skeleton, a closed triangle \
            surface (its skeleton is then extracted), or both (the mesh is then fitted to the \
            surface) to /v1/jobs, poll the job until it has succeeded, then read its quality \
            and skeleton and download its mesh. Errors are RFC 9457 problem documents. \
            With API keys configured, every /v1 call needs `Authorization: Bearer <key>` and a \
            key sees only its own jobs.",
        license(name = "MIT OR Apache-2.0", identifier = "MIT OR Apache-2.0")
    ),
    tags(
        (name = "jobs", description = "Submit, follow, list, cancel and delete meshing jobs"),
        (name = "meshes", description = "Results of succeeded jobs"),
        (name = "service", description = "Health, metrics and this document")
    ),
    components(schemas(
        Problem, JobDocument, JobStatus, JobFailure, JobInput, SurfaceInput, JobLinks,
        QualitySummary, Quality, ScaledJacobianStats, Histogram, BranchingPoint, StageTiming,
        StageQuality, SurfaceDistance, Extraction, SkeletonDocument,
        FormatName
    )),
    modifiers(&BearerAuth)
)]
pub struct ApiDoc;

struct BearerAuth;

impl Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(
                HttpBuilder::new()
                    .scheme(HttpAuthScheme::Bearer)
                    .description(Some("An API key, when the service has API keys"))
                    .build(),
            ),
        );
    }
}

/// The OpenAPI document of exactly the served routes.
pub fn spec() -> utoipa::openapi::OpenApi {
    super::routes::api_router().split_for_parts().1
}

/// [`spec`] as pretty JSON with a final newline, as committed in `openapi/openapi.json`.
pub fn spec_json() -> String {
    let mut s = spec()
        .to_pretty_json()
        .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
    s.push('\n');
    s
}
