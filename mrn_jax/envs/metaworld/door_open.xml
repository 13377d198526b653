<!-- door-open objects: Meta-world's doorlockB safe and door (sawyer_door_pull.xml).
     Dimensions from objects/assets/doorlockB.xml; meshes and cylinders replaced
     by primitive colliders MJX handles well:
       * the two handle grip cylinders along x (r 0.019 / 0.023) -> one capsule
         r 0.023 spanning the same x range [0.306, 0.449] (door_link frame);
       * the handle stem cylinder along y (r 0.013, half 0.047) -> capsule with
         the same ends;
       * the door plate is the original box (0.18, 0.01, 0.123).
     The safe walls collide with the hand (the door swings out toward the
     robot, away from them, so they are not paired with the door). Inertia of door_link is the compiled
     original's. The site "handle" carries the frame MuJoCo gives the original
     mesh geom "handle" (its inertial frame), which the observation reports. -->
<mujocoinclude>
  <worldbody>
    <body name="door" pos="0 0.9 0.15">
      <body name="doorlockB">
        <geom name="safe_left" type="box" pos="-0.204 0 0" size="0.016 0.106 0.15" rgba="0.3 0.32 0.35 1"/>
        <geom name="safe_right" type="box" pos="0.204 0 0" size="0.016 0.106 0.15" rgba="0.3 0.32 0.35 1"/>
        <geom name="safe_top" type="box" pos="0 0 0.138" size="0.188 0.106 0.012" rgba="0.3 0.32 0.35 1"/>
        <geom name="safe_bottom" type="box" pos="0 0 -0.138" size="0.189 0.106 0.012" rgba="0.3 0.32 0.35 1"/>
        <geom name="safe_back" type="box" pos="0 0.094 0" size="0.188 0.012 0.126" rgba="0.3 0.32 0.35 1"/>
        <body name="door_link" pos="-0.185 -0.1 0">
          <joint name="doorjoint" type="hinge" axis="0 0 1" range="-2 0" damping="2" armature="0.001"/>
          <inertial pos="0.223702 -0.020428 0" quat="0.555446 0.555434 0.437591 0.437592" mass="2.229822" diaginertia="0.043618 0.037338 0.01169"/>
          <geom name="door_plate" type="box" pos="0.185 0 0" size="0.18 0.01 0.123" rgba="0.3 0.32 0.35 1"/>
          <geom name="handle_stem" type="capsule" pos="0.325 -0.065 0" euler="1.5708 0 0" size="0.013 0.034" rgba="0.75 0.75 0.75 1"/>
          <geom name="handle_grip" type="capsule" pos="0.3775 -0.12 0" euler="0 1.5708 0" size="0.023 0.0485" rgba="0.75 0.75 0.75 1"/>
          <site name="handle" pos="0.37572163 -0.1071399 3.595e-05" quat="0.15117107 0.6907585 -0.15062095 0.69087866" size="0.005" rgba="1 0 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujocoinclude>
