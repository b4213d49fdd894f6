//! The packaging files agree with the service: every Kubernetes manifest and the compose file
//! parse, and their image, ports, probe paths, environment variables, volumes and secrets match
//! the service's flags, its OpenAPI paths and each other. The Dockerfile is checked as text.

use serde_yaml::Value;
use std::collections::BTreeSet;
use std::path::Path;

const PORT: u64 = 8080;
const DATA_DIR: &str = "/data";

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn image() -> String {
    format!("tubehex:{}", env!("CARGO_PKG_VERSION"))
}

/// Every YAML document of a file.
fn docs(path: &Path) -> Vec<Value> {
    use serde::Deserialize;
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_yaml::Deserializer::from_str(&text)
        .map(|d| Value::deserialize(d).unwrap_or_else(|e| panic!("{}: {e}", path.display())))
        .filter(|v| !v.is_null())
        .collect()
}

fn s<'a>(v: &'a Value, path: &str) -> &'a str {
    get(v, path)
        .as_str()
        .unwrap_or_else(|| panic!("{path} is not a string"))
}

fn get<'a>(v: &'a Value, path: &str) -> &'a Value {
    let mut cur = v;
    for key in path.split('.') {
        cur = match key.parse::<usize>() {
            Ok(i) => &cur[i],
            Err(_) => &cur[key],
        };
    }
    cur
}

/// The environment variables `tubehex serve` reads.
fn serve_env_vars() -> BTreeSet<String> {
    use clap::Args;
    let cmd = tubehex::service::ServeArgs::augment_args(clap::Command::new("serve"));
    cmd.get_arguments()
        .filter_map(|a| a.get_env())
        .map(|e| e.to_string_lossy().to_string())
        .collect()
}

fn api_paths() -> BTreeSet<String> {
    let spec: serde_json::Value =
        serde_json::from_str(&tubehex::service::openapi::spec_json()).unwrap();
    spec["paths"].as_object().unwrap().keys().cloned().collect()
}

fn manifests() -> Vec<(String, Value)> {
    let dir = root().join("deploy/kubernetes");
    let mut out = Vec::new();
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("yaml" | "yml")))
        .collect();
    names.sort();
    for p in names {
        for d in docs(&p) {
            out.push((p.file_name().unwrap().to_string_lossy().to_string(), d));
        }
    }
    out
}

fn kind<'a>(all: &'a [(String, Value)], kind: &str) -> &'a Value {
    let found: Vec<&Value> = all
        .iter()
        .map(|(_, d)| d)
        .filter(|d| d["kind"].as_str() == Some(kind))
        .collect();
    assert_eq!(found.len(), 1, "expected one {kind}");
    found[0]
}

#[test]
fn kubernetes_manifests_agree_with_the_service() {
    let all = manifests();
    // Every document has a kind and a name; kustomization lists every other file.
    for (file, d) in &all {
        assert!(d["kind"].is_string(), "{file}: no kind");
        if d["kind"] != "Kustomization" {
            assert!(d["metadata"]["name"].is_string(), "{file}: no name");
        }
    }
    let listed: BTreeSet<String> = kind(&all, "Kustomization")["resources"]
        .as_sequence()
        .unwrap()
        .iter()
        .map(|r| r.as_str().unwrap().to_string())
        .collect();
    let files: BTreeSet<String> = all
        .iter()
        .filter(|(_, d)| d["kind"] != "Kustomization")
        .map(|(f, _)| f.clone())
        .collect();
    assert_eq!(listed, files);

    let deployment = kind(&all, "Deployment");
    let pod = get(deployment, "spec.template.spec");
    let c = get(pod, "containers.0");
    assert_eq!(s(c, "image"), image());
    let args: Vec<&str> = c["args"]
        .as_sequence()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap())
        .collect();
    assert_eq!(args, ["serve", "--addr", &format!("0.0.0.0:{PORT}")]);
    let port = get(c, "ports.0");
    assert_eq!(port["containerPort"].as_u64(), Some(PORT));
    let port_name = s(port, "name");
    // Probes: the service's own paths, on the container port.
    let paths = api_paths();
    for (probe, path) in [("readinessProbe", "/readyz"), ("livenessProbe", "/healthz")] {
        let http = get(c, &format!("{probe}.httpGet"));
        assert_eq!(s(http, "path"), path, "{probe}");
        assert!(paths.contains(path), "{path} is not a route");
        assert_eq!(s(http, "port"), port_name, "{probe} port");
    }
    // Limits, non-root.
    for r in ["cpu", "memory"] {
        assert!(
            get(c, &format!("resources.limits.{r}")).is_string(),
            "no {r} limit"
        );
        assert!(
            get(c, &format!("resources.requests.{r}")).is_string(),
            "no {r} request"
        );
    }
    assert_eq!(
        get(pod, "securityContext.runAsNonRoot").as_bool(),
        Some(true)
    );
    assert_eq!(get(pod, "securityContext.runAsUser").as_u64(), Some(10001));
    // The Service targets the container port.
    let service = kind(&all, "Service");
    let sp = get(service, "spec.ports.0");
    assert_eq!(s(sp, "targetPort"), port_name);
    assert_eq!(
        get(service, "spec.selector"),
        get(deployment, "spec.template.metadata.labels")
    );
    // ConfigMap keys are flags of `tubehex serve`; the data folder is the mounted volume.
    let env_vars = serve_env_vars();
    let config = kind(&all, "ConfigMap");
    let data = config["data"].as_mapping().unwrap();
    for (k, v) in data {
        let k = k.as_str().unwrap();
        assert!(
            env_vars.contains(k),
            "ConfigMap key {k} is not a `tubehex serve` variable"
        );
        assert!(v.is_string(), "ConfigMap {k} must be a string");
    }
    assert_eq!(s(config, "data.TUBEHEX_DATA_DIR"), DATA_DIR);
    assert_eq!(
        s(c, "envFrom.0.configMapRef.name"),
        s(config, "metadata.name")
    );
    let mounts = c["volumeMounts"].as_sequence().unwrap();
    let mount_of = |path: &str| {
        mounts
            .iter()
            .find(|m| m["mountPath"].as_str() == Some(path))
            .map(|m| s(m, "name").to_string())
            .unwrap_or_else(|| panic!("nothing mounted at {path}"))
    };
    let volumes = pod["volumes"].as_sequence().unwrap();
    let volume = |name: &str| {
        volumes
            .iter()
            .find(|v| v["name"].as_str() == Some(name))
            .unwrap_or_else(|| panic!("no volume {name}"))
    };
    let pvc = kind(&all, "PersistentVolumeClaim");
    assert_eq!(
        s(
            volume(&mount_of(DATA_DIR)),
            "persistentVolumeClaim.claimName"
        ),
        s(pvc, "metadata.name")
    );
    // The API keys file is in the mounted Secret, under the name the ConfigMap gives.
    let secret = kind(&all, "Secret");
    let secret_name = s(secret, "metadata.name");
    let keys_file = Path::new(s(config, "data.TUBEHEX_API_KEYS_FILE"));
    let secrets_volume = volume(&mount_of(keys_file.parent().unwrap().to_str().unwrap()));
    assert_eq!(s(secrets_volume, "secret.secretName"), secret_name);
    let item = get(secrets_volume, "secret.items.0");
    assert_eq!(
        s(item, "path"),
        keys_file.file_name().unwrap().to_str().unwrap()
    );
    let secret_keys: BTreeSet<&str> = secret["stringData"]
        .as_mapping()
        .unwrap()
        .keys()
        .map(|k| k.as_str().unwrap())
        .collect();
    assert!(secret_keys.contains(s(item, "key")));
    for e in c["env"].as_sequence().unwrap() {
        let name = s(e, "name");
        assert!(
            env_vars.contains(name),
            "{name} is not a `tubehex serve` variable"
        );
        if let Some(r) = e["valueFrom"]["secretKeyRef"].as_mapping() {
            assert_eq!(r[&Value::from("name")].as_str(), Some(secret_name));
            assert!(secret_keys.contains(r[&Value::from("key")].as_str().unwrap()));
        }
    }
    // The keys file parses as the service reads it.
    let keys = tubehex::service::config::parse_keys(s(secret, "stringData.api-keys"));
    assert_eq!(keys.len(), 1);
}

#[test]
fn compose_file_agrees_with_the_service() {
    let compose = &docs(&root().join("deploy/docker-compose.yml"))[0];
    let svc = &compose["services"]["tubehex"];
    assert_eq!(s(svc, "image"), image());
    assert_eq!(s(svc, "build.context"), "..");
    assert!(root().join(s(svc, "build.dockerfile")).is_file());
    let ports: Vec<&str> = svc["ports"]
        .as_sequence()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap())
        .collect();
    assert_eq!(ports, [format!("{PORT}:{PORT}")]);
    let cmd: Vec<&str> = svc["command"]
        .as_sequence()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap())
        .collect();
    assert_eq!(cmd, ["serve", "--addr", &format!("0.0.0.0:{PORT}")]);
    let env_vars = serve_env_vars();
    for (k, _) in svc["environment"].as_mapping().unwrap() {
        let k = k.as_str().unwrap();
        assert!(
            env_vars.contains(k),
            "{k} is not a `tubehex serve` variable"
        );
    }
    assert_eq!(s(svc, "environment.TUBEHEX_DATA_DIR"), DATA_DIR);
    let volume = s(svc, "volumes.0");
    assert!(volume.ends_with(&format!(":{DATA_DIR}")), "{volume}");
    let named = volume.split(':').next().unwrap();
    assert!(compose["volumes"].as_mapping().unwrap().contains_key(named));
    let health: Vec<&str> = svc["healthcheck"]["test"]
        .as_sequence()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap())
        .collect();
    assert!(
        health
            .join(" ")
            .contains(&format!("/dev/tcp/127.0.0.1/{PORT}"))
    );
    assert!(health.join(" ").contains("GET /healthz"));
}

#[test]
fn dockerfile_agrees_with_the_service() {
    let text = std::fs::read_to_string(root().join("Dockerfile")).unwrap();
    let lines: Vec<&str> = text
        .lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .collect();
    let has = |prefix: &str| lines.iter().any(|l| l.starts_with(prefix));
    assert_eq!(
        lines.iter().filter(|l| l.starts_with("FROM ")).count(),
        2,
        "multi-stage"
    );
    assert!(has(&format!("EXPOSE {PORT}")));
    assert!(has(&format!("VOLUME [\"{DATA_DIR}\"]")));
    assert!(has("USER 10001"), "non-root user");
    assert!(text.contains(&format!("TUBEHEX_DATA_DIR={DATA_DIR}")));
    assert!(has("HEALTHCHECK"));
    assert!(text.contains(&format!("/dev/tcp/127.0.0.1/{PORT}")) && text.contains("GET /healthz"));
    assert!(has("ENTRYPOINT [\"tubehex\"]"));
    assert!(has(&format!(
        "CMD [\"serve\", \"--addr\", \"0.0.0.0:{PORT}\"]"
    )));
    // The default image runs on any x86-64: a target CPU only when the builder asks for one
    // through the build argument (the comments show how).
    assert!(
        has("ARG RUSTFLAGS=\"\""),
        "RUSTFLAGS build argument, empty by default"
    );
    assert!(
        !lines.iter().any(|l| l.contains("target-cpu")),
        "no target CPU in the default build"
    );
    // What the build stage copies is what the manifest needs.
    for dir in ["src", "benches", "tests"] {
        assert!(text.contains(&format!("COPY {dir} ./{dir}")), "COPY {dir}");
    }
    let env_vars = serve_env_vars();
    for var in ["TUBEHEX_DATA_DIR", "TUBEHEX_LOG_FORMAT"] {
        assert!(env_vars.contains(var));
    }
}
