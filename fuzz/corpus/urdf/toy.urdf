<robot name="toy">
  <link name="pelvis"><collision><origin xyz="0 0 0.1"/><geometry><box size="0.2 0.25 0.4"/></geometry></collision></link>
  <link name="head"><collision><geometry><sphere radius="0.08"/></geometry></collision></link>
  <joint name="neck" type="fixed"><parent link="pelvis"/><child link="head"/><origin xyz="0 0 0.42"/></joint>
    <link name="left_upper"><collision><origin xyz="0 0 -0.1"/><geometry><cylinder radius="0.03" length="0.16"/></geometry></collision></link>
  <link name="left_roll"/>
  <link name="left_fore"><collision><origin xyz="0.09 0 0"/><geometry><box size="0.14 0.04 0.04"/></geometry></collision></link>
  <link name="left_hand"/>
  <joint name="left_pitch" type="revolute"><parent link="pelvis"/><child link="left_roll"/><origin xyz="0 0.18 0.25"/><axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>
  <joint name="left_roll_j" type="revolute"><parent link="left_roll"/><child link="left_upper"/><axis xyz="1 0 0"/><limit lower="-0.3" upper="1.6" effort="1" velocity="1"/></joint>
  <joint name="left_elbow" type="revolute"><parent link="left_upper"/><child link="left_fore"/><origin xyz="0 0 -0.2"/><axis xyz="0 1 0"/><limit lower="-2.0" upper="0.2" effort="1" velocity="1"/></joint>
  <joint name="left_wrist" type="revolute"><parent link="left_fore"/><child link="left_hand"/><origin xyz="0.18 0 0"/><axis xyz="1 0 0"/><limit lower="-1.5" upper="1.5" effort="1" velocity="1"/></joint>

  <link name="right_upper"><collision><origin xyz="0 0 -0.1"/><geometry><cylinder radius="0.03" length="0.16"/></geometry></collision></link>
  <link name="right_roll"/>
  <link name="right_fore"><collision><origin xyz="0.09 0 0"/><geometry><box size="0.14 0.04 0.04"/></geometry></collision></link>
  <link name="right_hand"/>
  <joint name="right_pitch" type="revolute"><parent link="pelvis"/><child link="right_roll"/><origin xyz="0 -0.18 0.25"/><axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>
  <joint name="right_roll_j" type="revolute"><parent link="right_roll"/><child link="right_upper"/><axis xyz="1 0 0"/><limit lower="-1.6" upper="0.3" effort="1" velocity="1"/></joint>
  <joint name="right_elbow" type="revolute"><parent link="right_upper"/><child link="right_fore"/><origin xyz="0 0 -0.2"/><axis xyz="0 1 0"/><limit lower="-2.0" upper="0.2" effort="1" velocity="1"/></joint>
  <joint name="right_wrist" type="revolute"><parent link="right_fore"/><child link="right_hand"/><origin xyz="0.18 0 0"/><axis xyz="1 0 0"/><limit lower="-1.5" upper="1.5" effort="1" velocity="1"/></joint>
</robot>
