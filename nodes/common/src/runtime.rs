//! Starting and stopping a node: the command line, the domain id (`ROS_DOMAIN_ID`, which ros2-client
//! ignores by itself), the context and node (parameters declared, so `ros2 param list/get` show them),
//! the spinner thread (graph, parameter services), a [`Logger`] to `/rosout` and stderr, and a
//! [`Shutdown`] that Ctrl-C, SIGTERM and SIGHUP trigger.

use crate::args::{Level, RosArgs};
use crate::names::Names;
use crate::params::{ParamSpec, Params};
use ros2_client::{
    parameters::SetParametersResult, ros2::LogLevel, rosout::NodeLoggingHandle, rosout::RosoutRaw,
    Context, ContextOptions, Node, NodeName, NodeOptions,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Any startup error, as text for the user.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// Set once on Ctrl-C / SIGTERM / SIGHUP (or [`Shutdown::trigger`]); every loop of a node watches it.
#[derive(Clone)]
pub struct Shutdown {
    flag: Arc<AtomicBool>,
    tx: async_channel::Sender<()>,
    rx: async_channel::Receiver<()>,
}

impl Default for Shutdown {
    fn default() -> Self {
        Self::new()
    }
}

impl Shutdown {
    /// A shutdown not yet connected to signals.
    pub fn new() -> Shutdown {
        let (tx, rx) = async_channel::bounded(1);
        Shutdown {
            flag: Arc::new(AtomicBool::new(false)),
            tx,
            rx,
        }
    }

    /// Trigger on SIGINT, SIGTERM and SIGHUP. Only one process-wide handler can exist.
    pub fn install_signal_handler(&self) -> Result<(), BoxError> {
        let me = self.clone();
        ctrlc::set_handler(move || me.trigger())?;
        Ok(())
    }

    pub fn trigger(&self) {
        self.flag.store(true, Ordering::SeqCst);
        self.tx.close();
    }

    pub fn is_set(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }

    /// Resolves once shutdown is triggered.
    pub async fn wait(&self) {
        while !self.is_set() {
            // Closing the channel wakes every receiver.
            let _ = self.rx.recv().await;
        }
    }

    /// Drive `fut` on this thread until it ends or shutdown is triggered.
    pub fn block_on(&self, fut: impl std::future::Future<Output = ()>) {
        use futures::FutureExt;
        futures::executor::block_on(async {
            futures::select! {
                _ = self.wait().fuse() => {},
                _ = fut.fuse() => {},
            }
        });
    }

    /// Sleep up to `d`, returning early (true) when shutdown is triggered.
    pub fn sleep(&self, d: Duration) -> bool {
        let deadline = std::time::Instant::now() + d;
        while !self.is_set() {
            let now = std::time::Instant::now();
            if now >= deadline {
                return false;
            }
            std::thread::sleep((deadline - now).min(Duration::from_millis(50)));
        }
        true
    }
}

/// Logs to `/rosout` (when enabled) and stderr, like rclcpp's console output. Cheap to clone; usable
/// from any thread.
#[derive(Clone)]
pub struct Logger {
    handle: Arc<NodeLoggingHandle>,
    name: String,
    level: Level,
    stdout: bool,
}

impl Logger {
    fn log(&self, level: Level, msg: &str) {
        if level < self.level {
            return;
        }
        let (ros, tag) = match level {
            Level::Debug => (LogLevel::Debug, "DEBUG"),
            Level::Info => (LogLevel::Info, "INFO"),
            Level::Warn => (LogLevel::Warn, "WARN"),
            Level::Error => (LogLevel::Error, "ERROR"),
            Level::Fatal => (LogLevel::Fatal, "FATAL"),
        };
        let now = ros2_client::builtin_interfaces::Time::now();
        self.handle
            .rosout_raw(now, ros, &self.name, msg, file!(), "<node>", line!());
        if self.stdout {
            let t = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0.0, |d| d.as_secs_f64());
            // One write per line, so lines of processes sharing a log file do not interleave.
            let line = format!("[{tag}] [{t:.6}] [{}]: {msg}\n", self.name);
            let _ = std::io::Write::write_all(&mut std::io::stderr().lock(), line.as_bytes());
        }
    }

    pub fn debug(&self, msg: impl AsRef<str>) {
        self.log(Level::Debug, msg.as_ref());
    }
    pub fn info(&self, msg: impl AsRef<str>) {
        self.log(Level::Info, msg.as_ref());
    }
    pub fn warn(&self, msg: impl AsRef<str>) {
        self.log(Level::Warn, msg.as_ref());
    }
    pub fn error(&self, msg: impl AsRef<str>) {
        self.log(Level::Error, msg.as_ref());
    }
}

/// Messages of the DDS and ROS libraries (the `log` crate) on stderr when `TROCAR_DDS_LOG` is set to a
/// level (`error`, `warn`, `info`, `debug`, `trace`): for diagnosing interoperability problems.
struct DdsLog(log::LevelFilter);

impl log::Log for DdsLog {
    fn enabled(&self, m: &log::Metadata) -> bool {
        m.level() <= self.0
    }
    fn log(&self, r: &log::Record) {
        if self.enabled(r.metadata()) {
            eprintln!("[dds {} {}] {}", r.level(), r.target(), r.args());
        }
    }
    fn flush(&self) {}
}

fn init_dds_log() {
    let Ok(level) = std::env::var("TROCAR_DDS_LOG") else {
        return;
    };
    let Ok(filter) = level.parse::<log::LevelFilter>() else {
        return;
    };
    if log::set_boxed_logger(Box::new(DdsLog(filter))).is_ok() {
        log::set_max_level(filter);
    }
}

/// `ROS_DOMAIN_ID` (0 when unset or empty), checked against the range DDS ports allow.
pub fn domain_id_from_env() -> Result<u16, BoxError> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(s) if !s.trim().is_empty() => {
            let id: u16 = s
                .trim()
                .parse()
                .map_err(|_| format!("ROS_DOMAIN_ID='{s}' is not a number in 0..=232"))?;
            if id > 232 {
                return Err(format!("ROS_DOMAIN_ID={id} is outside 0..=232").into());
            }
            Ok(id)
        }
        _ => Ok(0),
    }
}

/// A node's `main`: run `run`; an error is printed as a FATAL line and exits with code 1.
pub fn main_with(node: &str, run: fn() -> Result<(), BoxError>) {
    if let Err(e) = run() {
        eprintln!("[FATAL] [{node}]: {e}");
        std::process::exit(1);
    }
}

/// A running node with everything a trocar node needs.
pub struct RosNode {
    pub node: Node,
    pub context: Context,
    pub names: Names,
    pub params: Params,
    pub log: Logger,
    pub shutdown: Shutdown,
    pub args: RosArgs,
    pub domain_id: u16,
    spinner: Option<std::thread::JoinHandle<()>>,
    discovery_refresh: Option<(Shutdown, std::thread::JoinHandle<()>)>,
}

impl RosNode {
    /// Parse the command line, load the parameters and start node `default_name` (renamable with
    /// `__node:=`) in the namespace given by `__ns:=` (default `/`).
    pub fn start(default_name: &str, specs: &[ParamSpec]) -> Result<RosNode, BoxError> {
        init_dds_log();
        let args = RosArgs::from_env()?;
        if let Some(extra) = args.other.iter().find(|a| a.as_str() != "--") {
            if extra == "--help" || extra == "-h" {
                print_help(default_name, specs);
                std::process::exit(0);
            }
            return Err(format!(
                "unexpected argument '{extra}': node options go after --ros-args (e.g. --ros-args -p name:=value); see --help"
            )
            .into());
        }
        let name = args.resolved_node_name(default_name);
        let namespace = args.resolved_namespace(&name, "/");
        let names = Names::new(&namespace, &name, &args.remaps)?;
        let (params, warnings) = Params::load(specs, &args, &names.fully_qualified(), &name)?;
        let domain_id = domain_id_from_env()?;

        let context = Context::with_options(ContextOptions::new().domain_id(domain_id))?;
        // Declaring passes the validator; later changes (the parameter services) are refused.
        let started = Arc::new(AtomicBool::new(false));
        let started_flag = started.clone();
        let mut options = NodeOptions::new()
            .enable_rosout(args.rosout)
            .start_parameter_services(true)
            .parameter_validator(Box::new(move |name: &str, _| -> SetParametersResult {
                if started_flag.load(Ordering::SeqCst) {
                    Err(format!(
                        "'{name}' is read at startup only: restart the node with --ros-args -p {name}:=VALUE"
                    ))
                } else {
                    Ok(())
                }
            }));
        for (k, v) in params.values() {
            options = options.declare_parameter(k, v.clone());
        }
        let mut node = context.new_node(NodeName::new(&namespace, &name)?, options)?;
        started.store(true, Ordering::SeqCst);
        let spinner = node.spinner()?;
        let spinner = std::thread::Builder::new()
            .name("ros-spinner".into())
            .spawn(move || {
                let _ = futures::executor::block_on(spinner.spin());
            })?;
        let log = Logger {
            handle: Arc::new(node.logging_handle()),
            name: if namespace == "/" {
                name.clone()
            } else {
                format!(
                    "{}.{name}",
                    namespace.trim_start_matches('/').replace('/', ".")
                )
            },
            level: args.log_level,
            stdout: args.stdout_logs,
        };
        for w in warnings {
            log.warn(w);
        }
        let shutdown = Shutdown::new();
        shutdown.install_signal_handler()?;
        let discovery_refresh = match start_discovery_refresh(&context) {
            Ok(r) => Some(r),
            Err(e) => {
                log.warn(format!(
                    "ros_discovery_info refresh not started ({e}): peers that miss this node's announcement will not list it"
                ));
                None
            }
        };
        Ok(RosNode {
            node,
            context,
            names,
            params,
            log,
            shutdown,
            args,
            domain_id,
            spinner: Some(spinner),
            discovery_refresh,
        })
    }

    /// Resolve a topic/service/action name (`~/x`, relative or absolute) with the remap rules.
    pub fn name(&self, name: &str) -> Result<ros2_client::Name, BoxError> {
        Ok(self.names.ros(name)?)
    }

    /// Number of matched remote readers of a topic (ROS name), e.g. to wait for a feedback subscriber.
    pub fn subscriber_count(context: &Context, ros_topic: &str) -> usize {
        let dds = format!("rt{ros_topic}");
        context
            .domain_participant()
            .discovered_readers()
            .iter()
            .filter(|r| r.subscription_topic_data.topic_name == dds)
            .count()
    }

    /// Stop the spinner and give it a moment to end, so the participant is disposed and the node
    /// leaves the graph promptly.
    pub fn stop(mut self) {
        // The refresher holds a clone of the context: join it first, so the context is dropped with
        // this node and announces that the node left.
        if let Some((stop, h)) = self.discovery_refresh.take() {
            stop.trigger();
            let _ = h.join();
        }
        self.node.stop_spinner();
        if let Some(h) = self.spinner.take() {
            join_within(h, Duration::from_secs(2));
        }
    }
}

/// Join `thread` if it ends within `timeout`; false (and left running) if it does not.
pub fn join_within(thread: std::thread::JoinHandle<()>, timeout: Duration) -> bool {
    let deadline = std::time::Instant::now() + timeout;
    while !thread.is_finished() && std::time::Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    let finished = thread.is_finished();
    if finished {
        let _ = thread.join();
    }
    finished
}

/// When the refresher publishes: every 2 s for the first 20 s after start, then every 10 s.
fn discovery_refresh_delay(elapsed: Duration) -> Duration {
    if elapsed < Duration::from_secs(20) {
        Duration::from_secs(2)
    } else {
        Duration::from_secs(10)
    }
}

/// Publish this participant's `ros_discovery_info` (its nodes and their endpoints) again and again.
///
/// ros2-client publishes it only when an endpoint is created. rclpy (rmw_fastrtps) reads the topic
/// with history depth 1 for all writers together, so when several nodes start at once (or a tool
/// joins later and gets every writer's sample at the same time) one node's samples can replace
/// another's before they are read, and that node stays out of `ros2 node list` for good. A fresh
/// sample, at a time of its own, fills the gap. Same content, same participant id: peers that
/// already list the node see no change.
fn start_discovery_refresh(
    context: &Context,
) -> Result<(Shutdown, std::thread::JoinHandle<()>), BoxError> {
    use ros2_client::builtin_topics::ros_discovery;
    use ros2_client::dds::rustdds::TopicKind;
    use ros2_client::entities_info::ParticipantEntitiesInfo;

    let participant = context.domain_participant();
    let topic = participant.create_topic(
        ros_discovery::TOPIC_NAME.to_string(),
        ros_discovery::TYPE_NAME.to_string(),
        &ros_discovery::QOS_PUB,
        TopicKind::NoKey,
    )?;
    let writer = participant
        .create_publisher(&ros_discovery::QOS_PUB)?
        .create_datawriter_no_key_cdr::<ParticipantEntitiesInfo>(&topic, None)?;
    let stop = Shutdown::new();
    let stopped = stop.clone();
    let context = context.clone();
    let handle = std::thread::Builder::new()
        .name("ros-discovery-refresh".into())
        .spawn(move || {
            let started = std::time::Instant::now();
            while !stopped.sleep(discovery_refresh_delay(started.elapsed())) {
                // A failed write is retried at the next tick; nothing else depends on it.
                let _ = writer.write(context.participant_entities_info(), None);
            }
        })?;
    Ok((stop, handle))
}

fn print_help(name: &str, specs: &[ParamSpec]) {
    println!("{name}: a trocar ROS 2 node.\n");
    println!("usage: {name} [--ros-args [-p NAME:=VALUE]... [--params-file FILE]... [-r FROM:=TO]... [--log-level LEVEL] [--]]\n");
    println!("parameters:");
    for s in specs {
        println!(
            "  {:<28} {:<40} {}",
            s.name,
            format!("{:?}", s.default),
            s.description
        );
    }
    println!("\nenvironment: ROS_DOMAIN_ID (0..=232, default 0)");
}
