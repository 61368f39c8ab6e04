<mujoco model="engsim_INPUT.2">
  <compiler angle="radian" />
  <option timestep="0.001" gravity="0 0 0" integrator="RK4" />
  <statistic extent="1.87988" center="1.5366 0.0693 0.661" />
  <visual>
    <global offwidth="1920" offheight="1080" />
  </visual>
  <default>
    <geom contype="0" conaffinity="0" mass="0" density="0" />
    <site group="3" />
    <tendon group="3" />
  </default>
  <worldbody>
    <geom name="floor" size="2.81982 2.81982 0.01" pos="1.5366 0.0693 0.363003" type="plane" group="2" rgba="0.92 0.92 0.9 1" />
    <site name="mount1_compression_anchor" pos="-69.39867811865476 -0.24 -70.24867811865474" />
    <site name="mount1_lateral_anchor" pos="1.312 -100.24 0.462" />
    <site name="mount1_foreaft_anchor" pos="72.02267811865474 -0.24 -70.24867811865475" />
    <site name="mount2_compression_anchor" pos="79.61259614569708 -0.21300000000000952 -62.52203910498374" />
    <site name="mount2_lateral_anchor" pos="1.8980000000000121 99.787 0.41" />
    <site name="mount2_foreaft_anchor" pos="-61.034039104983734 -0.21299999999999228 -77.30459614569709" />
    <site name="mount3_compression_anchor" pos="-24.539904510252075 0.21 -96.16058262890682" />
    <site name="mount3_lateral_anchor" pos="1.342 -99.79 0.432" />
    <site name="mount3_foreaft_anchor" pos="97.93458262890682 0.21 -25.449904510252075" />
    <site name="mount4_compression_anchor" pos="72.54067811865475 0.23599999999999133 -70.29467811865474" />
    <site name="mount4_lateral_anchor" pos="1.8300000000000123 100.236 0.416" />
    <site name="mount4_foreaft_anchor" pos="-68.88067811865474 0.23600000000000865 -70.29467811865476" />
    <light name="key" pos="3.41648 -1.81058 4.42076" dir="-0.408248 0.408248 -0.816497" type="directional" />
    <body name="engine" pos="1.5366 0.0693 0.661">
      <inertial pos="0.0 0.0 0.0" mass="276.7" fullinertia="15.8 11.64 15.69 0.8 -0.9 3.2" />
      <joint name="engine_free" type="free" />
      <geom name="wire0" size="0.00375976 0.244" pos="0.0494 0.1667 -0.251" quat="0.707107 0 0.707107 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire1" size="0.00375976 0.15185" pos="-0.1946 0.01485 -0.251" quat="0.707107 -0.707107 0 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire2" size="0.00375976 0.0874461" pos="-0.2096 -0.22315 -0.251" quat="0.707107 -0.696626 0.121293 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire3" size="0.00375976 0.293" pos="0.0684 -0.3093 -0.251" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire4" size="0.00375976 0.08615" pos="0.3614 -0.22315 -0.251" quat="0.707107 0.707107 0 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire5" size="0.00375976 0.034" pos="0.3274 -0.137 -0.251" quat="0.707107 0 0.707107 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire6" size="0.00375976 0.15185" pos="0.2934 0.01485 -0.251" quat="0.707107 0.707107 0 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire7" size="0.00375976 0.1505" pos="0.2934 0.1667 -0.1005" quat="0 1 0 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire8" size="0.00375976 0.100778" pos="0.3434 0.1667 0.1375" quat="0.256668 0 -0.9665 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire9" size="0.00375976 0.103325" pos="0.2934 0.1667 0.251" quat="0.611705 0 0.791086 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire10" size="0.00375976 0.0960013" pos="0.1214 0.1667 0.2135" quat="0.911441 0 0.411431 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire11" size="0.00375976 0.0960013" pos="-0.0226 0.1667 0.2135" quat="0.411431 0 0.911441 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire12" size="0.00375976 0.103325" pos="-0.1946 0.1667 0.251" quat="0.791086 0 0.611705 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire13" size="0.00375976 0.100778" pos="-0.2446 0.1667 0.1375" quat="0.9665 0 -0.256668 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire14" size="0.00375976 0.1505" pos="-0.1946 0.1667 -0.1005" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire15" size="0.00375976 0.1505" pos="0.2934 -0.137 -0.1005" quat="0 1 0 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire16" size="0.00375976 0.100778" pos="0.3434 -0.137 0.1375" quat="0.256668 0 -0.9665 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire17" size="0.00375976 0.103325" pos="0.2934 -0.137 0.251" quat="0.611705 0 0.791086 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire18" size="0.00375976 0.0960013" pos="0.1214 -0.137 0.2135" quat="0.911441 0 0.411431 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire19" size="0.00375976 0.0960013" pos="-0.0226 -0.137 0.2135" quat="0.411431 0 0.911441 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire20" size="0.00375976 0.103325" pos="-0.1946 -0.137 0.251" quat="0.791086 0 0.611705 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire21" size="0.00375976 0.100778" pos="-0.2446 -0.137 0.1375" quat="0.9665 0 -0.256668 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire22" size="0.00375976 0.1505" pos="-0.1946 -0.137 -0.1005" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire23" size="0.00375976 0.15185" pos="0.3934 0.01485 0.225" quat="0.707107 -0.707107 0 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire24" size="0.00375976 0.15185" pos="0.1934 0.01485 0.277" quat="0.707107 -0.707107 0 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire25" size="0.00375976 0.15185" pos="-0.0946 0.01485 0.277" quat="0.707107 -0.707107 0 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire26" size="0.00375976 0.15185" pos="-0.2946 0.01485 0.225" quat="0.707107 -0.707107 0 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire27" size="0.00375976 0.100981" pos="-0.2096 -0.22315 -0.0005" quat="0.866053 -0.492542 0.0857588 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire28" size="0.00375976 0.1" pos="-0.2246 -0.3093 -0.151" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire29" size="0.00375976 0.293" pos="0.0684 -0.3093 -0.051" quat="0.707107 0 -0.707107 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire30" size="0.00375976 0.1" pos="0.3614 -0.3093 -0.151" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire31" size="0.00375976 0.08615" pos="0.3614 -0.22315 -0.051" quat="0.707107 0.707107 0 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire32" size="0.00375976 0.1" pos="0.3614 -0.137 -0.151" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire33" size="0.00375976 0.034" pos="0.3274 -0.137 -0.051" quat="0.707107 0 0.707107 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="wire34" size="0.00375976 0.10549" pos="0.3274 -0.22315 -0.0005" quat="0.510529 0.799824 0.315659 0" type="capsule" rgba="0.15 0.25 0.45 1" />
      <geom name="mount1_block" size="0.0281982 0.0187988 0.0187988" pos="-0.2246 -0.3093 -0.199" quat="0.92388 0 -0.382683 0" type="box" group="1" rgba="0.2 0.2 0.2 1" />
      <geom name="mount2_block" size="0.0281982 0.0187988 0.0187988" pos="0.3614 -0.2823 -0.251" quat="0 0.333807 0 0.942641" type="box" group="1" rgba="0.2 0.2 0.2 1" />
      <geom name="mount3_block" size="0.0281982 0.0187988 0.0187988" pos="-0.1946 0.1407 -0.229" quat="0.793353 0 -0.608761 0" type="box" group="1" rgba="0.2 0.2 0.2 1" />
      <geom name="mount4_block" size="0.0281982 0.0187988 0.0187988" pos="0.2934 0.1667 -0.245" quat="0 0.382683 0 0.92388" type="box" group="1" rgba="0.2 0.2 0.2 1" />
      <site name="cg" size="0.0187988" group="0" rgba="0.9 0.1 0.1 1" pos="0.0 0.0 0.0" />
      <site name="mount1_site" pos="-0.2245999999999999 -0.3093 -0.199" />
      <site name="mount2_site" pos="0.36139999999999994 -0.2823 -0.25100000000000006" />
      <site name="mount3_site" pos="-0.19459999999999988 0.1407 -0.22900000000000004" />
      <site name="mount4_site" pos="0.2934000000000001 0.1667 -0.24500000000000005" />
    </body>
  </worldbody>
  <tendon>
    <spatial name="mount1_compression" width="0.00187988" stiffness="223667.0" damping="45.0" rgba="0.8 0.5 0.1 1" springlength="100.0 100.0">
      <site site="mount1_compression_anchor" />
      <site site="mount1_site" />
    </spatial>
    <spatial name="mount1_lateral" width="0.00187988" stiffness="44733.0" damping="100.0" rgba="0.8 0.5 0.1 1" springlength="100.0 100.0">
      <site site="mount1_lateral_anchor" />
      <site site="mount1_site" />
    </spatial>
    <spatial name="mount1_foreaft" width="0.00187988" stiffness="44733.0" damping="150.0" rgba="0.8 0.5 0.1 1" springlength="100.0 100.0">
      <site site="mount1_foreaft_anchor" />
      <site site="mount1_site" />
    </spatial>
    <spatial name="mount2_compression" width="0.00187988" stiffness="170167.0" damping="45.0" rgba="0.8 0.5 0.1 1" springlength="100.0 100.0">
      <site site="mount2_compression_anchor" />
      <site site="mount2_site" />
    </spatial>
    <spatial name="mount2_lateral" width="0.00187988" stiffness="126050.0" damping="100.0" rgba="0.8 0.5 0.1 1" springlength="100.0 100.0">
      <site site="mount2_lateral_anchor" />
      <site site="mount2_site" />
    </spatial>
    <spatial name="mount2_foreaft" width="0.00187988" stiffness="48619.0" damping="150.0" rgba="0.8 0.5 0.1 1" springlength="100.0 100.0">
      <site site="mount2_foreaft_anchor" />
      <site site="mount2_site" />
    </spatial>
    <spatial name="mount3_compression" width="0.00187988" stiffness="217167.0" damping="45.0" rgba="0.8 0.5 0.1 1" springlength="100.0 100.0">
      <site site="mount3_compression_anchor" />
      <site site="mount3_site" />
    </spatial>
    <spatial name="mount3_lateral" width="0.00187988" stiffness="434334.0" damping="100.0" rgba="0.8 0.5 0.1 1" springlength="100.0 100.0">
      <site site="mount3_lateral_anchor" />
      <site site="mount3_site" />
    </spatial>
    <spatial name="mount3_foreaft" width="0.00187988" stiffness="108583.0" damping="150.0" rgba="0.8 0.5 0.1 1" springlength="100.0 100.0">
      <site site="mount3_foreaft_anchor" />
      <site site="mount3_site" />
    </spatial>
    <spatial name="mount4_compression" width="0.00187988" stiffness="232167.0" damping="45.0" rgba="0.8 0.5 0.1 1" springlength="100.0 100.0">
      <site site="mount4_compression_anchor" />
      <site site="mount4_site" />
    </spatial>
    <spatial name="mount4_lateral" width="0.00187988" stiffness="464334.0" damping="100.0" rgba="0.8 0.5 0.1 1" springlength="100.0 100.0">
      <site site="mount4_lateral_anchor" />
      <site site="mount4_site" />
    </spatial>
    <spatial name="mount4_foreaft" width="0.00187988" stiffness="116083.0" damping="150.0" rgba="0.8 0.5 0.1 1" springlength="100.0 100.0">
      <site site="mount4_foreaft_anchor" />
      <site site="mount4_site" />
    </spatial>
  </tendon>
</mujoco>
