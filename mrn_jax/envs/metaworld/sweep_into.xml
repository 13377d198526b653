<!-- sweep-into objects: basic_scene_b's table top with a hole, and the puck
     (sawyer_xyz/sawyer_table_with_hole.xml). The scene's table plane at z = 0 is
     the bottom of the hole (the original's big table box top); the four
     collision boxes of basic_scene_b (body tablelink at (0, 0.6, 0)) are the
     top, z in [-0.05, 0.05], leaving the hole x in [-0.08, 0.08],
     y in [0.76, 0.92] around (0, 0.84).
     Puck: box half 0.02, mass 0.01, inertia 1e5 (as the original: it cannot
     tip), friction 1 0.1 0.002, condim 4, solref 0.01 1, solimp 0.99 0.99 0.01;
     it starts resting on the top (the original XML's z = 0.02 is inside the
     top; Meta-world's reset takes the settled height, about 0.0699). -->
<mujocoinclude>
  <worldbody>
    <body name="tablelink_b" pos="0 0.6 0">
      <geom name="top_front" type="box" pos="0 -0.12 0" size="0.08 0.28 0.05" rgba="0.55 0.4 0.3 1"/>
      <geom name="top_left" type="box" pos="-0.39 0 0" size="0.31 0.4 0.05" rgba="0.55 0.4 0.3 1"/>
      <geom name="top_right" type="box" pos="0.39 0 0" size="0.31 0.4 0.05" rgba="0.55 0.4 0.3 1"/>
      <geom name="top_back" type="box" pos="0 0.36 0" size="0.08 0.04 0.05" rgba="0.55 0.4 0.3 1"/>
    </body>
    <body name="obj" pos="0 0.6 0.0699">
      <freejoint name="objjoint"/>
      <inertial pos="0 0 0" mass="0.01" diaginertia="100000 100000 100000"/>
      <geom name="objGeom" type="box" size="0.02 0.02 0.02" friction="1 0.1 0.002" condim="4" solref="0.01 1" solimp="0.99 0.99 0.01" rgba="0.6 0.4 0.2 1"/>
    </body>
    <site name="goal" pos="0 0.84 0.02" size="0.02" rgba="0 0 0.8 1"/>
  </worldbody>
</mujocoinclude>
