//! Typed ids of the parts of a room (style.md §7 "Ids"): indices into the model's lists,
//! one type per list, so a robot index can never be used as a body index. String ids live
//! only in the scene; [`crate::model::Model`] maps these back to them for messages.

macro_rules! id_type {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub struct $name(pub u32);

        impl $name {
            /// The index into the model's list.
            pub fn index(self) -> usize {
                self.0 as usize
            }

            /// The id of entry `i` of the model's list (lists are bounded far below u32).
            pub fn from_index(i: usize) -> Self {
                Self(i as u32)
            }
        }
    };
}

id_type!(
    /// A robot (device) of the scene: `Model::robots[i]`.
    RobotId
);
id_type!(
    /// A scene body: `Model::bodies[i]`.
    BodyId
);
id_type!(
    /// A sensor: `Model::sensors[i]`.
    SensorId
);
id_type!(
    /// A tracked tool (marker set): `Model::tools[i]`.
    ToolId
);
id_type!(
    /// A control task: `Model::tasks[i]`.
    TaskId
);
id_type!(
    /// A calibration stage: `Model::stages[i]`.
    StageId
);
