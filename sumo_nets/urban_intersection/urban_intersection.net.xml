<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-14T03:32:34.037998+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="urban_intersection.nod.xml"/>
        <edge-files value="urban_intersection.edg.xml"/>
        <connection-files value="urban_intersection.con.xml"/>
        <type-files value="urban_intersection.typ.xml"/>
    </input>

    <output>
        <output-file value="urban_intersection.net.xml"/>
    </output>

    <processing>
        <offset.disable-normalization value="true"/>
    </processing>

    <tls_building>
        <tls.cycle.time value="120"/>
        <tls.allred.time value="2"/>
        <tls.layout value="incoming"/>
    </tls_building>

    <junctions>
        <no-turnarounds value="true"/>
        <internal-junctions.vehicle-width value="2.55"/>
    </junctions>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" internalJunctionsVehicleWidth="2.55" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="-250.00,-250.00,250.00,250.00" origBoundary="-250.00,-250.00,250.00,250.00" projParameter="!"/>

    <type id="urban" priority="7" numLanes="2" speed="13.89" width="3.20"/>

    <edge id=":centre_0" function="internal">
        <lane id=":centre_0_0" index="0" speed="9.11" length="18.71" width="3.20" shape="-4.80,16.40 -5.53,11.32 -7.70,7.70 -11.33,5.52 -16.40,4.80"/>
    </edge>
    <edge id=":centre_1" function="internal">
        <lane id=":centre_1_0" index="0" speed="13.89" length="32.80" width="3.20" shape="-4.80,16.40 -4.80,-16.40"/>
        <lane id=":centre_1_1" index="1" speed="13.89" length="32.80" width="3.20" shape="-1.60,16.40 -1.60,-16.40"/>
    </edge>
    <edge id=":centre_3" function="internal">
        <lane id=":centre_3_0" index="0" speed="11.24" length="29.03" width="3.20" shape="-1.60,16.40 -0.47,8.53 2.90,2.90 8.53,-0.47 16.40,-1.60"/>
    </edge>
    <edge id=":centre_4" function="internal">
        <lane id=":centre_4_0" index="0" speed="9.11" length="18.71" width="3.20" shape="16.40,4.80 11.32,5.53 7.70,7.70 5.52,11.33 4.80,16.40"/>
    </edge>
    <edge id=":centre_5" function="internal">
        <lane id=":centre_5_0" index="0" speed="13.89" length="32.80" width="3.20" shape="16.40,4.80 -16.40,4.80"/>
        <lane id=":centre_5_1" index="1" speed="13.89" length="32.80" width="3.20" shape="16.40,1.60 -16.40,1.60"/>
    </edge>
    <edge id=":centre_7" function="internal">
        <lane id=":centre_7_0" index="0" speed="11.24" length="29.03" width="3.20" shape="16.40,1.60 8.53,0.47 2.90,-2.90 -0.47,-8.53 -1.60,-16.40"/>
    </edge>
    <edge id=":centre_8" function="internal">
        <lane id=":centre_8_0" index="0" speed="9.11" length="18.71" width="3.20" shape="4.80,-16.40 5.53,-11.32 7.70,-7.70 11.33,-5.52 16.40,-4.80"/>
    </edge>
    <edge id=":centre_9" function="internal">
        <lane id=":centre_9_0" index="0" speed="13.89" length="32.80" width="3.20" shape="4.80,-16.40 4.80,16.40"/>
        <lane id=":centre_9_1" index="1" speed="13.89" length="32.80" width="3.20" shape="1.60,-16.40 1.60,16.40"/>
    </edge>
    <edge id=":centre_11" function="internal">
        <lane id=":centre_11_0" index="0" speed="11.24" length="29.03" width="3.20" shape="1.60,-16.40 0.47,-8.53 -2.90,-2.90 -8.53,0.47 -16.40,1.60"/>
    </edge>
    <edge id=":centre_12" function="internal">
        <lane id=":centre_12_0" index="0" speed="9.11" length="18.71" width="3.20" shape="-16.40,-4.80 -11.32,-5.53 -7.70,-7.70 -5.52,-11.33 -4.80,-16.40"/>
    </edge>
    <edge id=":centre_13" function="internal">
        <lane id=":centre_13_0" index="0" speed="13.89" length="32.80" width="3.20" shape="-16.40,-4.80 16.40,-4.80"/>
        <lane id=":centre_13_1" index="1" speed="13.89" length="32.80" width="3.20" shape="-16.40,-1.60 16.40,-1.60"/>
    </edge>
    <edge id=":centre_15" function="internal">
        <lane id=":centre_15_0" index="0" speed="11.24" length="29.03" width="3.20" shape="-16.40,-1.60 -8.53,-0.47 -2.90,2.90 0.47,8.53 1.60,16.40"/>
    </edge>

    <edge id="east_in" from="east" to="centre" priority="7" type="urban">
        <lane id="east_in_0" index="0" speed="13.89" length="233.60" width="3.20" shape="250.00,4.80 16.40,4.80"/>
        <lane id="east_in_1" index="1" speed="13.89" length="233.60" width="3.20" shape="250.00,1.60 16.40,1.60"/>
    </edge>
    <edge id="east_out" from="centre" to="east" priority="7" type="urban">
        <lane id="east_out_0" index="0" speed="13.89" length="233.60" width="3.20" shape="16.40,-4.80 250.00,-4.80"/>
        <lane id="east_out_1" index="1" speed="13.89" length="233.60" width="3.20" shape="16.40,-1.60 250.00,-1.60"/>
    </edge>
    <edge id="north_in" from="north" to="centre" priority="7" type="urban">
        <lane id="north_in_0" index="0" speed="13.89" length="233.60" width="3.20" shape="-4.80,250.00 -4.80,16.40"/>
        <lane id="north_in_1" index="1" speed="13.89" length="233.60" width="3.20" shape="-1.60,250.00 -1.60,16.40"/>
    </edge>
    <edge id="north_out" from="centre" to="north" priority="7" type="urban">
        <lane id="north_out_0" index="0" speed="13.89" length="233.60" width="3.20" shape="4.80,16.40 4.80,250.00"/>
        <lane id="north_out_1" index="1" speed="13.89" length="233.60" width="3.20" shape="1.60,16.40 1.60,250.00"/>
    </edge>
    <edge id="south_in" from="south" to="centre" priority="7" type="urban">
        <lane id="south_in_0" index="0" speed="13.89" length="233.60" width="3.20" shape="4.80,-250.00 4.80,-16.40"/>
        <lane id="south_in_1" index="1" speed="13.89" length="233.60" width="3.20" shape="1.60,-250.00 1.60,-16.40"/>
    </edge>
    <edge id="south_out" from="centre" to="south" priority="7" type="urban">
        <lane id="south_out_0" index="0" speed="13.89" length="233.60" width="3.20" shape="-4.80,-16.40 -4.80,-250.00"/>
        <lane id="south_out_1" index="1" speed="13.89" length="233.60" width="3.20" shape="-1.60,-16.40 -1.60,-250.00"/>
    </edge>
    <edge id="west_in" from="west" to="centre" priority="7" type="urban">
        <lane id="west_in_0" index="0" speed="13.89" length="233.60" width="3.20" shape="-250.00,-4.80 -16.40,-4.80"/>
        <lane id="west_in_1" index="1" speed="13.89" length="233.60" width="3.20" shape="-250.00,-1.60 -16.40,-1.60"/>
    </edge>
    <edge id="west_out" from="centre" to="west" priority="7" type="urban">
        <lane id="west_out_0" index="0" speed="13.89" length="233.60" width="3.20" shape="-16.40,4.80 -250.00,4.80"/>
        <lane id="west_out_1" index="1" speed="13.89" length="233.60" width="3.20" shape="-16.40,1.60 -250.00,1.60"/>
    </edge>

    <tlLogic id="centre" type="static" programID="0" offset="0">
        <phase duration="25" state="GGGGrrrrrrrrrrrr"/>
        <phase duration="3"  state="yyyyrrrrrrrrrrrr"/>
        <phase duration="2"  state="rrrrrrrrrrrrrrrr"/>
        <phase duration="25" state="rrrrGGGGrrrrrrrr"/>
        <phase duration="3"  state="rrrryyyyrrrrrrrr"/>
        <phase duration="2"  state="rrrrrrrrrrrrrrrr"/>
        <phase duration="25" state="rrrrrrrrGGGGrrrr"/>
        <phase duration="3"  state="rrrrrrrryyyyrrrr"/>
        <phase duration="2"  state="rrrrrrrrrrrrrrrr"/>
        <phase duration="25" state="rrrrrrrrrrrrGGGG"/>
        <phase duration="3"  state="rrrrrrrrrrrryyyy"/>
        <phase duration="2"  state="rrrrrrrrrrrrrrrr"/>
    </tlLogic>

    <junction id="centre" type="traffic_light" x="0.00" y="0.00" incLanes="north_in_0 north_in_1 east_in_0 east_in_1 south_in_0 south_in_1 west_in_0 west_in_1" intLanes=":centre_0_0 :centre_1_0 :centre_1_1 :centre_3_0 :centre_4_0 :centre_5_0 :centre_5_1 :centre_7_0 :centre_8_0 :centre_9_0 :centre_9_1 :centre_11_0 :centre_12_0 :centre_13_0 :centre_13_1 :centre_15_0" shape="-6.40,16.40 6.40,16.40 6.68,13.34 7.51,10.84 8.90,8.90 10.84,7.51 13.34,6.68 16.40,6.40 16.40,-6.40 13.34,-6.68 10.84,-7.51 8.90,-8.90 7.51,-10.84 6.68,-13.34 6.40,-16.40 -6.40,-16.40 -6.68,-13.34 -7.51,-10.84 -8.90,-8.90 -10.84,-7.51 -13.34,-6.68 -16.40,-6.40 -16.40,6.40 -13.34,6.68 -10.84,7.51 -8.90,8.90 -7.51,10.84 -6.68,13.34" radius="10.00">
        <request index="0"  response="0000000000000000" foes="0000000001100000" cont="0"/>
        <request index="1"  response="0000000000000000" foes="1111100011100000" cont="0"/>
        <request index="2"  response="0000000000000000" foes="1111100011100000" cont="0"/>
        <request index="3"  response="0000011000000000" foes="1110011011100000" cont="0"/>
        <request index="4"  response="0000011000000000" foes="0000011000000000" cont="0"/>
        <request index="5"  response="0000111000001111" foes="1000111000001111" cont="0"/>
        <request index="6"  response="0000111000001111" foes="1000111000001111" cont="0"/>
        <request index="7"  response="0110111000001110" foes="0110111000001110" cont="0"/>
        <request index="8"  response="0000000000000000" foes="0110000000000000" cont="0"/>
        <request index="9"  response="0000000000000000" foes="1110000011111000" cont="0"/>
        <request index="10" response="0000000000000000" foes="1110000011111000" cont="0"/>
        <request index="11" response="0000000000000110" foes="1110000011100110" cont="0"/>
        <request index="12" response="0000000000000110" foes="0000000000000110" cont="0"/>
        <request index="13" response="0000111100001110" foes="0000111110001110" cont="0"/>
        <request index="14" response="0000111100001110" foes="0000111110001110" cont="0"/>
        <request index="15" response="0000111001101110" foes="0000111001101110" cont="0"/>
    </junction>
    <junction id="east" type="dead_end" x="250.00" y="0.00" incLanes="east_out_0 east_out_1" intLanes="" shape="250.00,0.00 250.00,-6.40 250.00,0.00"/>
    <junction id="north" type="dead_end" x="0.00" y="250.00" incLanes="north_out_0 north_out_1" intLanes="" shape="0.00,250.00 6.40,250.00 0.00,250.00"/>
    <junction id="south" type="dead_end" x="0.00" y="-250.00" incLanes="south_out_0 south_out_1" intLanes="" shape="0.00,-250.00 -6.40,-250.00 0.00,-250.00"/>
    <junction id="west" type="dead_end" x="-250.00" y="0.00" incLanes="west_out_0 west_out_1" intLanes="" shape="-250.00,0.00 -250.00,6.40 -250.00,0.00"/>

    <connection from="east_in" to="north_out" fromLane="0" toLane="0" via=":centre_4_0" tl="centre" linkIndex="4" dir="r" state="o"/>
    <connection from="east_in" to="west_out" fromLane="0" toLane="0" via=":centre_5_0" tl="centre" linkIndex="5" dir="s" state="o"/>
    <connection from="east_in" to="west_out" fromLane="1" toLane="1" via=":centre_5_1" tl="centre" linkIndex="6" dir="s" state="o"/>
    <connection from="east_in" to="south_out" fromLane="1" toLane="1" via=":centre_7_0" tl="centre" linkIndex="7" dir="l" state="o"/>
    <connection from="north_in" to="west_out" fromLane="0" toLane="0" via=":centre_0_0" tl="centre" linkIndex="0" dir="r" state="O"/>
    <connection from="north_in" to="south_out" fromLane="0" toLane="0" via=":centre_1_0" tl="centre" linkIndex="1" dir="s" state="O"/>
    <connection from="north_in" to="south_out" fromLane="1" toLane="1" via=":centre_1_1" tl="centre" linkIndex="2" dir="s" state="O"/>
    <connection from="north_in" to="east_out" fromLane="1" toLane="1" via=":centre_3_0" tl="centre" linkIndex="3" dir="l" state="o"/>
    <connection from="south_in" to="east_out" fromLane="0" toLane="0" via=":centre_8_0" tl="centre" linkIndex="8" dir="r" state="O"/>
    <connection from="south_in" to="north_out" fromLane="0" toLane="0" via=":centre_9_0" tl="centre" linkIndex="9" dir="s" state="O"/>
    <connection from="south_in" to="north_out" fromLane="1" toLane="1" via=":centre_9_1" tl="centre" linkIndex="10" dir="s" state="O"/>
    <connection from="south_in" to="west_out" fromLane="1" toLane="1" via=":centre_11_0" tl="centre" linkIndex="11" dir="l" state="o"/>
    <connection from="west_in" to="south_out" fromLane="0" toLane="0" via=":centre_12_0" tl="centre" linkIndex="12" dir="r" state="o"/>
    <connection from="west_in" to="east_out" fromLane="0" toLane="0" via=":centre_13_0" tl="centre" linkIndex="13" dir="s" state="o"/>
    <connection from="west_in" to="east_out" fromLane="1" toLane="1" via=":centre_13_1" tl="centre" linkIndex="14" dir="s" state="o"/>
    <connection from="west_in" to="north_out" fromLane="1" toLane="1" via=":centre_15_0" tl="centre" linkIndex="15" dir="l" state="o"/>

    <connection from=":centre_0" to="west_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":centre_1" to="south_out" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":centre_1" to="south_out" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":centre_3" to="east_out" fromLane="0" toLane="1" dir="l" state="M"/>
    <connection from=":centre_4" to="north_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":centre_5" to="west_out" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":centre_5" to="west_out" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":centre_7" to="south_out" fromLane="0" toLane="1" dir="l" state="M"/>
    <connection from=":centre_8" to="east_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":centre_9" to="north_out" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":centre_9" to="north_out" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":centre_11" to="west_out" fromLane="0" toLane="1" dir="l" state="M"/>
    <connection from=":centre_12" to="south_out" fromLane="0" toLane="0" dir="r" state="M"/>
    <connection from=":centre_13" to="east_out" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":centre_13" to="east_out" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":centre_15" to="north_out" fromLane="0" toLane="1" dir="l" state="M"/>

</net>
