<!--
  The shelf of the shelves task (alpromp.sim.tasks.shelves): a box standing on the table under the
  object, 20 x 20 cm, its top at the context's height z above the table.  Inserted into iiwa14.xml
  before the object (alpromp.sim.world.load_model with shelf=True).  A mocap body, so that
  World.reset can move it under the object (a world geom moved after compiling is missed by the
  collision midphase); its half-height, 0.16 m (alpromp.sim.world.SHELF_HALF_SIZE), reaches below
  the table top for every z of the task region, 0 to 0.30 m.  Class "env": it collides with the
  robot and the object, like the table.
-->
    <body name="shelf" mocap="true" pos="0 0 -5">
      <geom name="shelf" class="env" type="box" size="0.1 0.1 0.16" rgba="0.45 0.3 0.2 1"/>
    </body>
