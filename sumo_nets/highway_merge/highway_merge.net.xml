<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-14T02:53:07.655363+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="highway_merge.nod.xml"/>
        <edge-files value="highway_merge.edg.xml"/>
        <connection-files value="highway_merge.con.xml"/>
        <type-files value="highway_merge.typ.xml"/>
    </input>

    <output>
        <output-file value="highway_merge.net.xml"/>
    </output>

    <processing>
        <offset.disable-normalization value="true"/>
    </processing>

    <junctions>
        <no-turnarounds value="true"/>
    </junctions>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="0.00,-80.50,3500.00,0.00" origBoundary="0.00,-80.50,3500.00,0.00" projParameter="!"/>

    <type id="motorway" priority="13" numLanes="3" speed="33.33" oneway="1" width="3.50"/>
    <type id="ramp" priority="10" numLanes="1" speed="22.22" oneway="1" width="3.50"/>

    <edge id=":acc_end_0" function="internal">
        <lane id=":acc_end_0_0" index="0" speed="33.33" length="8.00" width="3.50" shape="1796.00,-8.75 1804.00,-8.75"/>
        <lane id=":acc_end_0_1" index="1" speed="33.33" length="8.00" width="3.50" shape="1796.00,-5.25 1804.00,-5.25"/>
        <lane id=":acc_end_0_2" index="2" speed="33.33" length="8.00" width="3.50" shape="1796.00,-1.75 1804.00,-1.75"/>
    </edge>
    <edge id=":merge_0" function="internal">
        <lane id=":merge_0_0" index="0" speed="33.33" length="3.00" width="3.50" shape="1498.50,-8.75 1501.50,-8.75"/>
        <lane id=":merge_0_1" index="1" speed="33.33" length="3.00" width="3.50" shape="1498.50,-5.25 1501.50,-5.25"/>
        <lane id=":merge_0_2" index="2" speed="33.33" length="3.00" width="3.50" shape="1498.50,-1.75 1501.50,-1.75"/>
    </edge>
    <edge id=":merge_3" function="internal">
        <lane id=":merge_3_0" index="0" speed="27.77" length="3.00" width="3.50" shape="1498.50,-12.25 1501.50,-12.25"/>
    </edge>

    <edge id="main_acc" from="merge" to="acc_end" priority="13" type="motorway">
        <lane id="main_acc_0" index="0" speed="33.33" length="294.50" width="3.50" acceleration="1" shape="1501.50,-12.25 1796.00,-12.25"/>
        <lane id="main_acc_1" index="1" speed="33.33" length="294.50" width="3.50" shape="1501.50,-8.75 1796.00,-8.75"/>
        <lane id="main_acc_2" index="2" speed="33.33" length="294.50" width="3.50" shape="1501.50,-5.25 1796.00,-5.25"/>
        <lane id="main_acc_3" index="3" speed="33.33" length="294.50" width="3.50" shape="1501.50,-1.75 1796.00,-1.75"/>
    </edge>
    <edge id="main_down" from="acc_end" to="end" priority="13" type="motorway">
        <lane id="main_down_0" index="0" speed="33.33" length="1696.00" width="3.50" shape="1804.00,-8.75 3500.00,-8.75"/>
        <lane id="main_down_1" index="1" speed="33.33" length="1696.00" width="3.50" shape="1804.00,-5.25 3500.00,-5.25"/>
        <lane id="main_down_2" index="2" speed="33.33" length="1696.00" width="3.50" shape="1804.00,-1.75 3500.00,-1.75"/>
    </edge>
    <edge id="main_up" from="start" to="merge" priority="13" type="motorway">
        <lane id="main_up_0" index="0" speed="33.33" length="1498.50" width="3.50" shape="0.00,-8.75 1498.50,-8.75"/>
        <lane id="main_up_1" index="1" speed="33.33" length="1498.50" width="3.50" shape="0.00,-5.25 1498.50,-5.25"/>
        <lane id="main_up_2" index="2" speed="33.33" length="1498.50" width="3.50" shape="0.00,-1.75 1498.50,-1.75"/>
    </edge>
    <edge id="on_ramp" from="on_ramp_start" to="merge" priority="10" type="ramp" shape="1050.00,-80.50 1055.00,-80.45 1060.00,-80.31 1065.00,-80.07 1070.00,-79.74 1075.00,-79.31 1080.00,-78.79 1085.00,-78.18 1090.00,-77.47 1095.00,-76.69 1100.00,-75.81 1105.00,-74.85 1110.00,-73.82 1115.00,-72.70 1120.00,-71.51 1125.00,-70.25 1130.00,-68.92 1135.00,-67.53 1140.00,-66.07 1145.00,-64.56 1150.00,-63.00 1155.00,-61.39 1160.00,-59.74 1165.00,-58.04 1170.00,-56.32 1175.00,-54.56 1180.00,-52.78 1185.00,-50.98 1190.00,-49.16 1195.00,-47.33 1200.00,-45.50 1205.00,-43.67 1210.00,-41.84 1215.00,-40.02 1220.00,-38.22 1225.00,-36.44 1230.00,-34.68 1235.00,-32.96 1240.00,-31.26 1245.00,-29.61 1250.00,-28.00 1255.00,-26.44 1260.00,-24.93 1265.00,-23.47 1270.00,-22.08 1275.00,-20.75 1280.00,-19.49 1285.00,-18.30 1290.00,-17.18 1295.00,-16.15 1300.00,-15.19 1305.00,-14.31 1310.00,-13.53 1315.00,-12.82 1320.00,-12.21 1325.00,-11.69 1330.00,-11.26 1335.00,-10.93 1340.00,-10.69 1345.00,-10.55 1350.00,-10.50 1499.00,-10.50">
        <lane id="on_ramp_0" index="0" speed="22.22" length="458.32" width="3.50" shape="1050.02,-82.25 1055.03,-82.20 1060.07,-82.06 1065.10,-81.82 1070.13,-81.48 1075.17,-81.05 1080.20,-80.53 1085.23,-79.91 1090.26,-79.20 1095.29,-78.42 1100.32,-77.53 1105.34,-76.57 1110.37,-75.53 1115.39,-74.41 1120.42,-73.21 1125.44,-71.94 1130.46,-70.61 1135.48,-69.21 1140.50,-67.75 1145.51,-66.23 1150.53,-64.67 1155.54,-63.05 1160.56,-61.40 1165.57,-59.70 1170.58,-57.97 1175.58,-56.21 1180.59,-54.43 1185.60,-52.63 1190.60,-50.80 1195.60,-48.97 1200.60,-47.14 1205.60,-45.31 1210.60,-43.48 1215.60,-41.67 1220.59,-39.87 1225.58,-38.09 1230.58,-36.33 1235.57,-34.62 1240.56,-32.92 1245.54,-31.27 1250.53,-29.67 1255.51,-28.11 1260.50,-26.61 1265.48,-25.15 1270.46,-23.77 1275.44,-22.44 1280.42,-21.19 1285.39,-20.01 1290.37,-18.89 1295.34,-17.87 1300.32,-16.91 1305.29,-16.04 1310.26,-15.26 1315.23,-14.55 1320.20,-13.95 1325.17,-13.43 1330.13,-13.00 1335.10,-12.68 1340.07,-12.44 1345.03,-12.30 1350.01,-12.25 1498.50,-12.25"/>
    </edge>

    <junction id="acc_end" type="priority" x="1800.00" y="0.00" incLanes="main_acc_0 main_acc_1 main_acc_2 main_acc_3" intLanes=":acc_end_0_0 :acc_end_0_1 :acc_end_0_2" shape="1804.00,0.00 1804.00,-10.50 1800.96,-11.41 1799.04,-13.09 1797.81,-13.74 1796.00,-14.00 1796.00,0.00">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="end" type="dead_end" x="3500.00" y="0.00" incLanes="main_down_0 main_down_1 main_down_2" intLanes="" shape="3500.00,-10.50 3500.00,0.00"/>
    <junction id="merge" type="priority" x="1500.00" y="0.00" incLanes="main_up_0 main_up_1 main_up_2 on_ramp_0" intLanes=":merge_0_0 :merge_0_1 :merge_0_2 :merge_3_0" shape="1501.50,0.00 1501.50,-14.00 1498.50,-14.00 1498.50,0.00">
        <request index="0" response="0000" foes="0000" cont="0"/>
        <request index="1" response="0000" foes="0000" cont="0"/>
        <request index="2" response="0000" foes="0000" cont="0"/>
        <request index="3" response="0000" foes="0000" cont="0"/>
    </junction>
    <junction id="on_ramp_start" type="dead_end" x="1050.00" y="-80.50" incLanes="" intLanes="" shape="1050.00,-80.50 1050.03,-84.00"/>
    <junction id="start" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes="" shape="0.00,0.00 0.00,-10.50"/>

    <connection from="main_acc" to="main_down" fromLane="1" toLane="0" via=":acc_end_0_0" dir="s" state="M"/>
    <connection from="main_acc" to="main_down" fromLane="2" toLane="1" via=":acc_end_0_1" dir="s" state="M"/>
    <connection from="main_acc" to="main_down" fromLane="3" toLane="2" via=":acc_end_0_2" dir="s" state="M"/>
    <connection from="main_up" to="main_acc" fromLane="0" toLane="1" via=":merge_0_0" dir="s" state="M"/>
    <connection from="main_up" to="main_acc" fromLane="1" toLane="2" via=":merge_0_1" dir="s" state="M"/>
    <connection from="main_up" to="main_acc" fromLane="2" toLane="3" via=":merge_0_2" dir="s" state="M"/>
    <connection from="on_ramp" to="main_acc" fromLane="0" toLane="0" via=":merge_3_0" dir="s" state="M"/>

    <connection from=":acc_end_0" to="main_down" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":acc_end_0" to="main_down" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":acc_end_0" to="main_down" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":merge_0" to="main_acc" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from=":merge_0" to="main_acc" fromLane="1" toLane="2" dir="s" state="M"/>
    <connection from=":merge_0" to="main_acc" fromLane="2" toLane="3" dir="s" state="M"/>
    <connection from=":merge_3" to="main_acc" fromLane="0" toLane="0" dir="s" state="M"/>

</net>
