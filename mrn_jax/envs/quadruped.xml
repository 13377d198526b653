<!--
  Quadruped for MJX, following DM Control's suite/quadruped.xml (walk/run
  variant): the same bodies, link lengths, geom sizes and densities (hence
  masses and inertias), joints (axes, ranges, damping, armature), tendons,
  leg-coupling equalities, filtered position actuators and sensors.

  Changes for MJX's JAX implementation and speed:
  - flat plane floor only (no heightfield, walls, ball, target, rangefinders);
  - the ellipsoid torso and the cylinder eyes keep their mass and inertia but
    do not collide; the torso collides through a massless capsule proxy
    ("torso_collision": radius 0.2, x half-length 0.1, so it spans the
    ellipsoid's x and z extents);
  - no geom collides by contype/conaffinity: contacts come only from the
    explicit floor pairs below (torso proxy and every leg geom vs floor; no
    leg-leg or leg-torso self-collision);
  - solver Newton with few iterations (see <option>).
  The pair friction/solref/solimp reproduce what MuJoCo's geom mixing gives
  in DM Control's model (friction = max of the two geoms: 1.5 at the toes).
-->
<mujoco model="quadruped_mjx">
  <option timestep="0.005" iterations="4" ls_iterations="8"/>

  <visual>
    <headlight ambient=".4 .4 .4" diffuse=".8 .8 .8" specular="0.1 0.1 0.1"/>
    <map znear=".005" zfar="20"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".1 .2 .3" rgb2=".2 .3 .4"
             width="300" height="300" mark="edge" markrgb=".2 .3 .4"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance=".2"/>
    <material name="self" rgba=".7 .5 .3 1"/>
    <material name="effector" rgba=".7 .4 .2 1"/>
    <material name="eye" rgba="0 .2 1 1"/>
    <material name="site" rgba=".5 .5 .5 .3"/>
  </asset>

  <default>
    <geom solimp=".9 .99 .003" solref=".01 1" contype="0" conaffinity="0"/>
    <default class="body">
      <geom type="capsule" size=".08" condim="1" material="self" density="500"/>
      <joint type="hinge" damping="30" armature=".01" limited="true" solimplimit="0 .99 .01"/>
      <default class="hip">
        <default class="yaw">
          <joint axis="0 0 1" range="-50 50"/>
        </default>
        <default class="pitch">
          <joint axis="0 1 0" range="-20 60"/>
        </default>
        <geom fromto="0 0 0 .3 0 .11"/>
      </default>
      <default class="knee">
        <joint axis="0 1 0" range="-60 50"/>
        <geom size=".065" fromto="0 0 0 .25 0 -.25"/>
      </default>
      <default class="ankle">
        <joint axis="0 1 0" range="-45 55"/>
        <geom size=".055" fromto="0 0 0 0 0 -.25"/>
      </default>
      <default class="toe">
        <geom type="sphere" size=".08" material="effector" friction="1.5"/>
        <site type="sphere" size=".084" material="site" group="4"/>
      </default>
    </default>
    <default class="coupling">
      <equality solimp="0.95 0.99 0.01" solref=".005 .5"/>
    </default>
    <!-- Floor contact pairs: DM Control's geom defaults (solref .01 1,
         solimp .9 .99 .003), condim 3 (max of floor 3 and body 1). -->
    <default class="floor_pair">
      <pair condim="3" friction="1 1 .005 .0001 .0001" solref=".01 1" solimp=".9 .99 .003"/>
      <default class="toe_pair">
        <pair friction="1.5 1.5 .005 .0001 .0001"/>
      </default>
    </default>
    <general ctrllimited="true" gainprm="1000" biasprm="0 -1000" biastype="affine"
             dyntype="filter" dynprm=".1"/>
    <default class="yaw_act">
      <general ctrlrange="-1 1"/>
    </default>
    <default class="lift_act">
      <general ctrlrange="-1 1.1"/>
    </default>
    <default class="extend_act">
      <general ctrlrange="-.8 .8"/>
    </default>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="50 50 .5" material="grid"/>
    <light name="top" pos="0 0 6" dir="0 0 -1"/>
    <camera name="global" pos="-10 10 10" xyaxes="-1 -1 0 1 0 1" mode="trackcom"/>

    <body name="torso" childclass="body" pos="0 0 .57">
      <freejoint name="root"/>
      <camera name="x" pos="-1.7 0 1" xyaxes="0 -1 0 .75 0 1" mode="trackcom"/>
      <camera name="y" pos="0 4 2" xyaxes="-1 0 0 0 -.5 1" mode="trackcom"/>
      <camera name="egocentric" pos=".3 0 .11" xyaxes="0 -1 0 .4 0 1" fovy="60"/>
      <light name="light" pos="0 0 4" mode="trackcom"/>

      <geom name="eye_r" type="cylinder" size=".05" fromto=".1 -.07 .12 .31 -.07 .08" mass="0" material="eye"/>
      <geom name="eye_l" type="cylinder" size=".05" fromto=".1 .07 .12 .31 .07 .08" mass="0" material="eye"/>
      <geom name="torso" type="ellipsoid" size=".3 .27 .2" density="1000"/>
      <geom name="torso_collision" type="capsule" size=".2" fromto="-.1 0 0 .1 0 0" mass="0" group="3"/>
      <site name="torso" size=".05" rgba="1 0 0 1"/>

      <body name="hip_front_left" pos=".2 .2 0" euler="0 0 45" childclass="hip">
        <joint name="yaw_front_left" class="yaw"/>
        <joint name="pitch_front_left" class="pitch"/>
        <geom name="thigh_front_left"/>
        <body name="knee_front_left" pos=".3 0 .11" childclass="knee">
          <joint name="knee_front_left"/>
          <geom name="shin_front_left"/>
          <body name="ankle_front_left" pos=".25 0 -.25" childclass="ankle">
            <joint name="ankle_front_left"/>
            <geom name="foot_front_left"/>
            <body name="toe_front_left" pos="0 0 -.3" childclass="toe">
              <geom name="toe_front_left"/>
              <site name="toe_front_left"/>
            </body>
          </body>
        </body>
      </body>

      <body name="hip_front_right" pos=".2 -.2 0" euler="0 0 -45" childclass="hip">
        <joint name="yaw_front_right" class="yaw"/>
        <joint name="pitch_front_right" class="pitch"/>
        <geom name="thigh_front_right"/>
        <body name="knee_front_right" pos=".3 0 .11" childclass="knee">
          <joint name="knee_front_right"/>
          <geom name="shin_front_right"/>
          <body name="ankle_front_right" pos=".25 0 -.25" childclass="ankle">
            <joint name="ankle_front_right"/>
            <geom name="foot_front_right"/>
            <body name="toe_front_right" pos="0 0 -.3" childclass="toe">
              <geom name="toe_front_right"/>
              <site name="toe_front_right"/>
            </body>
          </body>
        </body>
      </body>

      <body name="hip_back_right" pos="-.2 -.2 0" euler="0 0 -135" childclass="hip">
        <joint name="yaw_back_right" class="yaw"/>
        <joint name="pitch_back_right" class="pitch"/>
        <geom name="thigh_back_right"/>
        <body name="knee_back_right" pos=".3 0 .11" childclass="knee">
          <joint name="knee_back_right"/>
          <geom name="shin_back_right"/>
          <body name="ankle_back_right" pos=".25 0 -.25" childclass="ankle">
            <joint name="ankle_back_right"/>
            <geom name="foot_back_right"/>
            <body name="toe_back_right" pos="0 0 -.3" childclass="toe">
              <geom name="toe_back_right"/>
              <site name="toe_back_right"/>
            </body>
          </body>
        </body>
      </body>

      <body name="hip_back_left" pos="-.2 .2 0" euler="0 0 135" childclass="hip">
        <joint name="yaw_back_left" class="yaw"/>
        <joint name="pitch_back_left" class="pitch"/>
        <geom name="thigh_back_left"/>
        <body name="knee_back_left" pos=".3 0 .11" childclass="knee">
          <joint name="knee_back_left"/>
          <geom name="shin_back_left"/>
          <body name="ankle_back_left" pos=".25 0 -.25" childclass="ankle">
            <joint name="ankle_back_left"/>
            <geom name="foot_back_left"/>
            <body name="toe_back_left" pos="0 0 -.3" childclass="toe">
              <geom name="toe_back_left"/>
              <site name="toe_back_left"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <pair class="floor_pair" geom1="floor" geom2="torso_collision"/>
    <pair class="toe_pair" geom1="floor" geom2="toe_front_left"/>
    <pair class="toe_pair" geom1="floor" geom2="toe_front_right"/>
    <pair class="toe_pair" geom1="floor" geom2="toe_back_right"/>
    <pair class="toe_pair" geom1="floor" geom2="toe_back_left"/>
    <pair class="floor_pair" geom1="floor" geom2="shin_front_left"/>
    <pair class="floor_pair" geom1="floor" geom2="shin_front_right"/>
    <pair class="floor_pair" geom1="floor" geom2="shin_back_right"/>
    <pair class="floor_pair" geom1="floor" geom2="shin_back_left"/>
    <pair class="floor_pair" geom1="floor" geom2="thigh_front_left"/>
    <pair class="floor_pair" geom1="floor" geom2="thigh_front_right"/>
    <pair class="floor_pair" geom1="floor" geom2="thigh_back_right"/>
    <pair class="floor_pair" geom1="floor" geom2="thigh_back_left"/>
    <pair class="floor_pair" geom1="floor" geom2="foot_front_left"/>
    <pair class="floor_pair" geom1="floor" geom2="foot_front_right"/>
    <pair class="floor_pair" geom1="floor" geom2="foot_back_right"/>
    <pair class="floor_pair" geom1="floor" geom2="foot_back_left"/>
  </contact>

  <tendon>
    <fixed name="coupling_front_left">
      <joint joint="pitch_front_left" coef=".333"/>
      <joint joint="knee_front_left" coef=".333"/>
      <joint joint="ankle_front_left" coef=".333"/>
    </fixed>
    <fixed name="coupling_front_right">
      <joint joint="pitch_front_right" coef=".333"/>
      <joint joint="knee_front_right" coef=".333"/>
      <joint joint="ankle_front_right" coef=".333"/>
    </fixed>
    <fixed name="coupling_back_right">
      <joint joint="pitch_back_right" coef=".333"/>
      <joint joint="knee_back_right" coef=".333"/>
      <joint joint="ankle_back_right" coef=".333"/>
    </fixed>
    <fixed name="coupling_back_left">
      <joint joint="pitch_back_left" coef=".333"/>
      <joint joint="knee_back_left" coef=".333"/>
      <joint joint="ankle_back_left" coef=".333"/>
    </fixed>

    <fixed name="extend_front_left">
      <joint joint="pitch_front_left" coef=".25"/>
      <joint joint="knee_front_left" coef="-.5"/>
      <joint joint="ankle_front_left" coef=".25"/>
    </fixed>
    <fixed name="lift_front_left">
      <joint joint="pitch_front_left" coef=".5"/>
      <joint joint="ankle_front_left" coef="-.5"/>
    </fixed>
    <fixed name="extend_front_right">
      <joint joint="pitch_front_right" coef=".25"/>
      <joint joint="knee_front_right" coef="-.5"/>
      <joint joint="ankle_front_right" coef=".25"/>
    </fixed>
    <fixed name="lift_front_right">
      <joint joint="pitch_front_right" coef=".5"/>
      <joint joint="ankle_front_right" coef="-.5"/>
    </fixed>
    <fixed name="extend_back_right">
      <joint joint="pitch_back_right" coef=".25"/>
      <joint joint="knee_back_right" coef="-.5"/>
      <joint joint="ankle_back_right" coef=".25"/>
    </fixed>
    <fixed name="lift_back_right">
      <joint joint="pitch_back_right" coef=".5"/>
      <joint joint="ankle_back_right" coef="-.5"/>
    </fixed>
    <fixed name="extend_back_left">
      <joint joint="pitch_back_left" coef=".25"/>
      <joint joint="knee_back_left" coef="-.5"/>
      <joint joint="ankle_back_left" coef=".25"/>
    </fixed>
    <fixed name="lift_back_left">
      <joint joint="pitch_back_left" coef=".5"/>
      <joint joint="ankle_back_left" coef="-.5"/>
    </fixed>
  </tendon>

  <equality>
    <tendon name="coupling_front_left" tendon1="coupling_front_left" class="coupling"/>
    <tendon name="coupling_front_right" tendon1="coupling_front_right" class="coupling"/>
    <tendon name="coupling_back_right" tendon1="coupling_back_right" class="coupling"/>
    <tendon name="coupling_back_left" tendon1="coupling_back_left" class="coupling"/>
  </equality>

  <actuator>
    <general name="yaw_front_left" class="yaw_act" joint="yaw_front_left"/>
    <general name="lift_front_left" class="lift_act" tendon="lift_front_left"/>
    <general name="extend_front_left" class="extend_act" tendon="extend_front_left"/>
    <general name="yaw_front_right" class="yaw_act" joint="yaw_front_right"/>
    <general name="lift_front_right" class="lift_act" tendon="lift_front_right"/>
    <general name="extend_front_right" class="extend_act" tendon="extend_front_right"/>
    <general name="yaw_back_right" class="yaw_act" joint="yaw_back_right"/>
    <general name="lift_back_right" class="lift_act" tendon="lift_back_right"/>
    <general name="extend_back_right" class="extend_act" tendon="extend_back_right"/>
    <general name="yaw_back_left" class="yaw_act" joint="yaw_back_left"/>
    <general name="lift_back_left" class="lift_act" tendon="lift_back_left"/>
    <general name="extend_back_left" class="extend_act" tendon="extend_back_left"/>
  </actuator>

  <sensor>
    <accelerometer name="imu_accel" site="torso"/>
    <gyro name="imu_gyro" site="torso"/>
    <velocimeter name="velocimeter" site="torso"/>
    <force name="force_toe_front_left" site="toe_front_left"/>
    <force name="force_toe_front_right" site="toe_front_right"/>
    <force name="force_toe_back_right" site="toe_back_right"/>
    <force name="force_toe_back_left" site="toe_back_left"/>
    <torque name="torque_toe_front_left" site="toe_front_left"/>
    <torque name="torque_toe_front_right" site="toe_front_right"/>
    <torque name="torque_toe_back_right" site="toe_back_right"/>
    <torque name="torque_toe_back_left" site="toe_back_left"/>
  </sensor>
</mujoco>
