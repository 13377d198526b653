<!-- hammer objects (sawyer_xyz/sawyer_hammer.xml, objects/assets/hammer.xml,
     hammerblock.xml). Cylinders replaced by primitives MJX handles well:
       * handle: the original capsule r 0.02, half 0.14 along x;
       * head: the two r 0.038 discs along y (half 0.016, at y = +-0.056):
         against the table, one capsule along y (r 0.038) between the disc
         centres, round about y like the discs, so the hammer tips onto its
         handle end as the original does; against the nail and the block, the
         striking (+y) disc as a box of half (0.038, 0.016, 0.038) with a flat
         face; the r 0.026 bar and the r 0.02 discs lie inside their
         silhouette and are drawn only;
       * nail head disc r 0.03 half 0.009 -> box (0.03, 0.009, 0.03);
       * block: one box with the outline of the original four (the nail runs
         in a slot of the original; here the nail is on its slide and only the
         hammer head meets the block).
     Inertias are the compiled original's (hammer 1.1 kg, nail 0.0886 kg). -->
<mujocoinclude>
  <worldbody>
    <body name="hammerbody" pos="0 0.6 0.038">
      <freejoint name="hammer_joint"/>
      <body name="hammer">
        <inertial pos="0.145455 0 0" quat="-0.000026 0.707036 -0.000026 0.707178" mass="1.1" diaginertia="0.005518 0.003672 0.002407"/>
        <geom name="HammerHandle" type="capsule" euler="0 1.5708 0" size="0.02 0.14" rgba="0.65 0 0 1"/>
        <geom name="HammerHead" type="box" pos="0.16 0.056 0" size="0.038 0.016 0.038" rgba="0.65 0.65 0.65 1"/>
        <geom name="HammerHeadBack" type="box" pos="0.16 -0.056 0" size="0.038 0.016 0.038" rgba="0.65 0.65 0.65 1"/>
        <geom name="HammerHeadRound" type="capsule" pos="0.16 0 0" euler="1.5708 0 0" size="0.038 0.056" rgba="0.65 0.65 0.65 0"/>
        <geom name="HammerHeadBar" type="box" pos="0.16 0 0" size="0.025 0.04 0.026" group="2" rgba="0.65 0.65 0.65 1"/>
      </body>
    </body>
    <body name="box" pos="0.24 0.85 0">
      <geom name="block" type="box" pos="0 0 0.11" size="0.1 0.1 0.11" rgba="0.55 0.4 0.3 1"/>
      <site name="nailHead" pos="0 -0.215 0.11" size="0.005" rgba="0.8 0 0 1"/>
      <site name="goal" pos="0 -0.11 0.11" size="0.005" rgba="0 0.8 0 1"/>
      <body name="nail_link" pos="0 -0.21 0.11">
        <joint name="NailSlideJoint" type="slide" axis="0 1 0" range="0 0.1" damping="2" armature="0.001"/>
        <inertial pos="0 0.024255 0" quat="0.707199 0.707015 0 0" mass="0.088593" diaginertia="0.000129 0.000129 0.000025"/>
        <geom name="nail_head" type="box" size="0.03 0.009 0.03" rgba="0.7 0.7 0.7 1"/>
        <geom name="nail_shaft" type="capsule" pos="0 0.057 0" euler="1.5708 0 0" size="0.01 0.05" rgba="0.7 0.7 0.7 1"/>
      </body>
    </body>
  </worldbody>
</mujocoinclude>
