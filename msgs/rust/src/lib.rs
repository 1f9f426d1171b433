//! Rust types of the ROS 2 interfaces trocar uses, for [`ros2_client`] 0.12.1.
//!
//! * [`msg`], [`srv`], [`action`]: the `trocar_msgs` package (`msgs/trocar_msgs/`).
//! * [`builtin_interfaces`], [`std_msgs`], [`geometry_msgs`], [`sensor_msgs`], [`visualization_msgs`],
//!   [`tf2_msgs`], [`rcl_interfaces`]: the parts of common_interfaces / rcl_interfaces / geometry2 that
//!   trocar publishes.
//!
//! Every message type implements [`RosMessage`]: its ROS type name (`TYPE_NAME`, e.g.
//! `"geometry_msgs/msg/PoseArray"`) and a description of its fields that `tests/definitions.rs` checks
//! against the `.msg/.srv/.action` files (field name, type, order, array-ness, constants, defaults).
//! The Rust field order *is* the wire order: CDR has no field names, so a wrong order or type is a
//! silent corruption, which is what that test is for.
//!
//! Services implement [`RosService`], actions [`RosAction`]; [`NodeExt`] creates ros2-client
//! publishers, subscriptions, servers, clients and action endpoints from those traits, so type names
//! and type parameters cannot disagree. [`qos`] holds the QoS profiles the suite uses.
//!
//! Reused from ros2-client rather than redefined: `rosout` logging (ros2-client's `Node` publishes
//! `rcl_interfaces/msg/Log` on `/rosout` itself, see [`rcl_interfaces::Log`]), and the action
//! machinery's `action_msgs` / `unique_identifier_msgs` types. [`builtin_interfaces::Time`] and
//! [`builtin_interfaces::Duration`] are our own (public `sec`/`nanosec`, `Default`, `PartialEq`, which
//! ros2-client's types lack), with lossless conversions to and from ros2-client's.

use ros2_client::{
    action::{ActionClientQosPolicies, ActionServerQosPolicies},
    dds::rustdds::Topic,
    ActionClient, ActionServer, ActionTypeName, Client, CreateResult, Message, MessageTypeName,
    Name, Node, Publisher, QosProfile, Server, ServiceMapping, ServiceTypeName, Subscription,
};

#[macro_use]
mod macros;

pub mod builtin_interfaces;
pub mod geometry_msgs;
pub mod qos;
pub mod rcl_interfaces;
pub mod sensor_msgs;
pub mod std_msgs;
pub mod tf2_msgs;
pub mod visualization_msgs;

mod trocar;
pub use trocar::{action, msg, srv};

/// Re-export, so users need not depend on ros2-client for the trait bound alone.
pub use ros2_client;

/// How a field is repeated, as written in a ROS definition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArrayKind {
    /// `T name`
    Single,
    /// `T[] name` (a CDR sequence: length prefix, then elements)
    Unbounded,
    /// `T[N] name` (a CDR array: exactly N elements, no length prefix)
    Fixed(usize),
}

/// The type of one field: a base type and its array-ness.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldType {
    /// A primitive (`"float64"`, `"string"`, …) or a full message type name (`"geometry_msgs/msg/Point"`).
    pub base: &'static str,
    pub array: ArrayKind,
}

/// One field of a message, in wire order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldDesc {
    /// The ROS field name (a Rust raw identifier such as `r#type` is reported as `type`).
    pub name: &'static str,
    pub ty: FieldType,
}

/// One constant of a message (`int32 ARROW=0`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConstDesc {
    pub name: &'static str,
    /// Primitive type name, e.g. `"int32"`.
    pub base: &'static str,
    /// The value, formatted with `Display`.
    pub value: String,
}

/// A ROS base type: a primitive or a message. Implemented for the primitives and by every message.
pub trait RosElement {
    /// ROS name of the type: `"uint32"`, `"string"`, or a message's `TYPE_NAME`.
    const ROS_BASE: &'static str;
}

/// A type that can be a message field: a [`RosElement`], a `Vec` of one, or an array of one.
pub trait RosField {
    fn field_type() -> FieldType;
}

impl<T: RosElement> RosField for Vec<T> {
    fn field_type() -> FieldType {
        FieldType {
            base: T::ROS_BASE,
            array: ArrayKind::Unbounded,
        }
    }
}

impl<T: RosElement, const N: usize> RosField for [T; N] {
    fn field_type() -> FieldType {
        FieldType {
            base: T::ROS_BASE,
            array: ArrayKind::Fixed(N),
        }
    }
}

macro_rules! primitives {
    ($($t:ty => $name:literal),* $(,)?) => {$(
        impl RosElement for $t {
            const ROS_BASE: &'static str = $name;
        }
        impl RosField for $t {
            fn field_type() -> FieldType {
                FieldType { base: $name, array: ArrayKind::Single }
            }
        }
    )*};
}

// `byte` and `char` map to u8 as well in ROS 2; trocar's definitions use `uint8` only.
primitives! {
    bool => "bool",
    i8 => "int8",
    u8 => "uint8",
    i16 => "int16",
    u16 => "uint16",
    i32 => "int32",
    u32 => "uint32",
    i64 => "int64",
    u64 => "uint64",
    f32 => "float32",
    f64 => "float64",
    String => "string",
}

/// A ROS message type (also the request/response of a service and the goal/result/feedback of an
/// action, which are messages on the wire).
pub trait RosMessage:
    Message + RosElement + Clone + std::fmt::Debug + PartialEq + Default + Send + Sync + 'static
{
    /// Full ROS type name, e.g. `"geometry_msgs/msg/PoseArray"` or
    /// `"trocar_msgs/srv/QueryReachability_Request"`.
    const TYPE_NAME: &'static str;

    /// The fields, in wire order.
    fn fields() -> Vec<FieldDesc>;

    /// The constants declared in the definition.
    fn constants() -> Vec<ConstDesc> {
        Vec::new()
    }

    /// ros2-client's name of this type, for topics. Only for `<pkg>/msg/<Name>` types.
    fn message_type_name() -> MessageTypeName {
        let (pkg, name) = split_type_name(Self::TYPE_NAME, "msg");
        MessageTypeName::new(pkg, name)
    }
}

/// A ROS service type.
pub trait RosService {
    type Request: RosMessage;
    type Response: RosMessage;
    /// Full ROS type name, e.g. `"trocar_msgs/srv/QueryReachability"`.
    const TYPE_NAME: &'static str;

    fn service_type_name() -> ServiceTypeName {
        let (pkg, name) = split_type_name(Self::TYPE_NAME, "srv");
        ServiceTypeName::new(pkg, name)
    }
}

/// A ROS action type.
pub trait RosAction {
    type Goal: RosMessage;
    type Result: RosMessage;
    type Feedback: RosMessage;
    /// Full ROS type name, e.g. `"trocar_msgs/action/PlanPlacement"`.
    const TYPE_NAME: &'static str;

    fn action_type_name() -> ActionTypeName {
        let (pkg, name) = split_type_name(Self::TYPE_NAME, "action");
        ActionTypeName::new(pkg, name)
    }
}

/// Splits `"pkg/<kind>/Name"` into `("pkg", "Name")`; panics when `kind` does not match (a
/// programming error caught by the crate's tests).
pub fn split_type_name<'a>(type_name: &'a str, kind: &str) -> (&'a str, &'a str) {
    let mut parts = type_name.split('/');
    match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(pkg), Some(k), Some(name), None)
            if k == kind && !pkg.is_empty() && !name.is_empty() =>
        {
            (pkg, name)
        }
        _ => panic!("{type_name:?} is not a <package>/{kind}/<Name> type name"),
    }
}

/// ros2-client endpoint constructors driven by the [`RosMessage`] / [`RosService`] / [`RosAction`]
/// traits. Services and actions always use [`ServiceMapping::Enhanced`], the mapping rmw_fastrtps
/// (the ROS 2 default) uses; the others make calls time out against rclpy.
pub trait NodeExt {
    /// A topic of message type `M`. `name` should be absolute (`Name::new("/", "tf")`).
    fn ros_topic<M: RosMessage>(&mut self, name: &Name, qos: &QosProfile) -> CreateResult<Topic>;
    fn ros_publisher<M: RosMessage>(
        &mut self,
        name: &Name,
        qos: &QosProfile,
    ) -> CreateResult<Publisher<M>>;
    fn ros_subscription<M: RosMessage>(
        &mut self,
        name: &Name,
        qos: &QosProfile,
    ) -> CreateResult<Subscription<M>>;
    fn ros_server<S: RosService>(
        &mut self,
        name: &Name,
        qos: &QosProfile,
    ) -> CreateResult<Server<S::Request, S::Response>>;
    fn ros_client<S: RosService>(
        &mut self,
        name: &Name,
        qos: &QosProfile,
    ) -> CreateResult<Client<S::Request, S::Response>>;
    fn ros_action_server<A: RosAction>(
        &mut self,
        name: &Name,
        qos: ActionServerQosPolicies,
    ) -> CreateResult<ActionServer<A::Goal, A::Result, A::Feedback>>;
    fn ros_action_client<A: RosAction>(
        &mut self,
        name: &Name,
        qos: ActionClientQosPolicies,
    ) -> CreateResult<ActionClient<A::Goal, A::Result, A::Feedback>>;
}

impl NodeExt for Node {
    fn ros_topic<M: RosMessage>(&mut self, name: &Name, qos: &QosProfile) -> CreateResult<Topic> {
        self.create_topic(name, M::message_type_name(), qos)
    }

    fn ros_publisher<M: RosMessage>(
        &mut self,
        name: &Name,
        qos: &QosProfile,
    ) -> CreateResult<Publisher<M>> {
        let topic = self.ros_topic::<M>(name, qos)?;
        self.create_publisher(&topic, Some(qos.clone()))
    }

    fn ros_subscription<M: RosMessage>(
        &mut self,
        name: &Name,
        qos: &QosProfile,
    ) -> CreateResult<Subscription<M>> {
        let topic = self.ros_topic::<M>(name, qos)?;
        self.create_subscription(&topic, Some(qos.clone()))
    }

    fn ros_server<S: RosService>(
        &mut self,
        name: &Name,
        qos: &QosProfile,
    ) -> CreateResult<Server<S::Request, S::Response>> {
        self.create_server(
            ServiceMapping::Enhanced,
            name,
            &S::service_type_name(),
            qos.clone(),
            qos.clone(),
        )
    }

    fn ros_client<S: RosService>(
        &mut self,
        name: &Name,
        qos: &QosProfile,
    ) -> CreateResult<Client<S::Request, S::Response>> {
        self.create_client(
            ServiceMapping::Enhanced,
            name,
            &S::service_type_name(),
            qos.clone(),
            qos.clone(),
        )
    }

    fn ros_action_server<A: RosAction>(
        &mut self,
        name: &Name,
        qos: ActionServerQosPolicies,
    ) -> CreateResult<ActionServer<A::Goal, A::Result, A::Feedback>> {
        self.create_action_server(ServiceMapping::Enhanced, name, &A::action_type_name(), qos)
    }

    fn ros_action_client<A: RosAction>(
        &mut self,
        name: &Name,
        qos: ActionClientQosPolicies,
    ) -> CreateResult<ActionClient<A::Goal, A::Result, A::Feedback>> {
        self.create_action_client(ServiceMapping::Enhanced, name, &A::action_type_name(), qos)
    }
}
