//! `visualization_msgs`: [`Marker`] and [`MarkerArray`] for RViz, with every field of ROS 2 Jazzy.

use crate::builtin_interfaces::Duration;
use crate::geometry_msgs::{Point, Pose, Vector3};
use crate::sensor_msgs::CompressedImage;
use crate::std_msgs::{ColorRGBA, Header};

ros_message! {
    "visualization_msgs/msg/UVCoordinate";
    /// Texture coordinate of one marker vertex.
    #[derive(Copy)]
    pub struct UVCoordinate {
        pub u: f32,
        pub v: f32,
    }
}

ros_message! {
    "visualization_msgs/msg/MeshFile";
    /// A mesh file sent inline (for `MESH_RESOURCE` markers with an `embedded://` resource).
    pub struct MeshFile {
        pub filename: String,
        pub data: Vec<u8>,
    }
}

ros_message! {
    "visualization_msgs/msg/Marker";
    /// One RViz marker. `(ns, id)` identifies it; `r#type` is one of the shape constants and
    /// `action` one of `ADD`/`MODIFY`/`DELETE`/`DELETEALL`.
    pub struct Marker {
        pub header: Header,
        /// Namespace; with `id` makes the marker's identity.
        pub ns: String,
        pub id: i32,
        /// Shape: `ARROW`, `CUBE`, …
        pub r#type: i32,
        /// `ADD` (= `MODIFY`), `DELETE` or `DELETEALL`.
        pub action: i32,
        pub pose: Pose,
        /// Size [m]; meaning depends on the shape.
        pub scale: Vector3,
        pub color: ColorRGBA,
        /// How long the marker stays; zero is forever.
        pub lifetime: Duration,
        /// Re-transform the marker into its frame every update.
        pub frame_locked: bool,
        /// Vertices for `LINE_*`, `*_LIST`, `POINTS`, `TRIANGLE_LIST`, `ARROW_STRIP`.
        pub points: Vec<Point>,
        /// Per-vertex colours (empty or as many as `points`).
        pub colors: Vec<ColorRGBA>,
        pub texture_resource: String,
        pub texture: CompressedImage,
        pub uv_coordinates: Vec<UVCoordinate>,
        /// Text of `TEXT_VIEW_FACING` markers.
        pub text: String,
        /// Mesh URI of `MESH_RESOURCE` markers (`package://`, `file://`, `embedded://`).
        pub mesh_resource: String,
        pub mesh_file: MeshFile,
        pub mesh_use_embedded_materials: bool,
    }
    consts {
        ARROW: i32 = 0,
        CUBE: i32 = 1,
        SPHERE: i32 = 2,
        CYLINDER: i32 = 3,
        LINE_STRIP: i32 = 4,
        LINE_LIST: i32 = 5,
        CUBE_LIST: i32 = 6,
        SPHERE_LIST: i32 = 7,
        POINTS: i32 = 8,
        TEXT_VIEW_FACING: i32 = 9,
        MESH_RESOURCE: i32 = 10,
        TRIANGLE_LIST: i32 = 11,
        ARROW_STRIP: i32 = 12,
        ADD: i32 = 0,
        MODIFY: i32 = 0,
        DELETE: i32 = 2,
        DELETEALL: i32 = 3,
    }
}

ros_message! {
    "visualization_msgs/msg/MarkerArray";
    /// Markers published together.
    pub struct MarkerArray {
        pub markers: Vec<Marker>,
    }
}
