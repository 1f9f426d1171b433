/// Declares a ROS message struct together with its [`RosMessage`](crate::RosMessage) description,
/// from one list of fields, so the described fields are the struct's fields by construction:
///
/// ```
/// use trocar_msgs::ros_message;
/// ros_message! {
///     "my_pkg/msg/Pair";
///     /// Two numbers.
///     pub struct Pair {
///         pub a: f64,
///         pub b: Vec<u32>,
///     }
///     consts {
///         LIMIT: i32 = 3,
///     }
/// }
/// assert_eq!(<Pair as trocar_msgs::RosMessage>::TYPE_NAME, "my_pkg/msg/Pair");
/// assert_eq!(Pair::LIMIT, 3);
/// ```
///
/// The struct derives `Clone, Debug, PartialEq, Default, Serialize, Deserialize` (write
/// `"pkg/msg/Name", manual_default;` to implement `Default` by hand, for definitions with default
/// values). The caller must have `serde` available. Field order is the wire order.
#[macro_export]
macro_rules! ros_message {
    (
        $type_name:literal, manual_default;
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$fmeta:meta])* pub $field:ident : $fty:ty ),* $(,)?
        }
        $( consts { $( $(#[$cmeta:meta])* $cname:ident : $cty:ty = $cval:expr ),* $(,)? } )?
    ) => {
        $crate::ros_message! { @impl [::std::clone::Clone, ::std::fmt::Debug, ::std::cmp::PartialEq]
            $type_name; $(#[$meta])* $name { $( $(#[$fmeta])* $field : $fty ),* }
            $( $( $(#[$cmeta])* $cname : $cty = $cval ),* )?
        }
    };
    (
        $type_name:literal;
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$fmeta:meta])* pub $field:ident : $fty:ty ),* $(,)?
        }
        $( consts { $( $(#[$cmeta:meta])* $cname:ident : $cty:ty = $cval:expr ),* $(,)? } )?
    ) => {
        $crate::ros_message! {
            @impl [::std::clone::Clone, ::std::fmt::Debug, ::std::cmp::PartialEq, ::std::default::Default]
            $type_name; $(#[$meta])* $name { $( $(#[$fmeta])* $field : $fty ),* }
            $( $( $(#[$cmeta])* $cname : $cty = $cval ),* )?
        }
    };
    (
        @impl [$($derive:path),*]
        $type_name:literal;
        $(#[$meta:meta])*
        $name:ident { $( $(#[$fmeta:meta])* $field:ident : $fty:ty ),* }
        $( $(#[$cmeta:meta])* $cname:ident : $cty:ty = $cval:expr ),*
    ) => {
        $(#[$meta])*
        #[doc = ""]
        #[doc = concat!("ROS type `", $type_name, "`.")]
        #[derive($($derive,)* serde::Serialize, serde::Deserialize)]
        pub struct $name {
            $( $(#[$fmeta])* pub $field : $fty, )*
        }

        impl $name {
            /// Full ROS type name.
            pub const TYPE_NAME: &'static str = $type_name;
            $( $(#[$cmeta])* pub const $cname : $cty = $cval; )*
        }

        impl $crate::ros2_client::Message for $name {}

        impl $crate::RosElement for $name {
            const ROS_BASE: &'static str = $type_name;
        }

        impl $crate::RosField for $name {
            fn field_type() -> $crate::FieldType {
                $crate::FieldType { base: $type_name, array: $crate::ArrayKind::Single }
            }
        }

        impl $crate::RosMessage for $name {
            const TYPE_NAME: &'static str = $type_name;

            fn fields() -> ::std::vec::Vec<$crate::FieldDesc> {
                ::std::vec![ $(
                    $crate::FieldDesc {
                        name: stringify!($field).trim_start_matches("r#"),
                        ty: <$fty as $crate::RosField>::field_type(),
                    }
                ),* ]
            }

            fn constants() -> ::std::vec::Vec<$crate::ConstDesc> {
                ::std::vec![ $(
                    $crate::ConstDesc {
                        name: stringify!($cname),
                        base: <$cty as $crate::RosElement>::ROS_BASE,
                        value: ::std::string::ToString::to_string(&$name::$cname),
                    }
                ),* ]
            }
        }
    };
}

/// Declares a service marker type implementing [`RosService`](crate::RosService).
#[macro_export]
macro_rules! ros_service {
    ($(#[$meta:meta])* $type_name:literal; pub struct $name:ident { $req:ty, $resp:ty }) => {
        $(#[$meta])*
        #[doc = ""]
        #[doc = concat!("ROS service type `", $type_name, "`.")]
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
        pub struct $name;

        impl $name {
            /// Full ROS type name.
            pub const TYPE_NAME: &'static str = $type_name;
        }

        impl $crate::RosService for $name {
            type Request = $req;
            type Response = $resp;
            const TYPE_NAME: &'static str = $type_name;
        }
    };
}

/// Declares an action marker type implementing [`RosAction`](crate::RosAction).
#[macro_export]
macro_rules! ros_action {
    ($(#[$meta:meta])* $type_name:literal; pub struct $name:ident { $goal:ty, $result:ty, $feedback:ty }) => {
        $(#[$meta])*
        #[doc = ""]
        #[doc = concat!("ROS action type `", $type_name, "`.")]
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
        pub struct $name;

        impl $name {
            /// Full ROS type name.
            pub const TYPE_NAME: &'static str = $type_name;
        }

        impl $crate::RosAction for $name {
            type Goal = $goal;
            type Result = $result;
            type Feedback = $feedback;
            const TYPE_NAME: &'static str = $type_name;
        }
    };
}
