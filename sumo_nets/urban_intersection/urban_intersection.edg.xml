<?xml version="1.0" encoding="UTF-8"?>
<edges xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/edges_file.xsd">
    <edge id="north_in" from="north" to="centre" type="urban" shape="0.00,250.00 0.00,0.00"/>
    <edge id="north_out" from="centre" to="north" type="urban" shape="0.00,0.00 0.00,250.00"/>
    <edge id="east_in" from="east" to="centre" type="urban" shape="250.00,0.00 0.00,0.00"/>
    <edge id="east_out" from="centre" to="east" type="urban" shape="0.00,0.00 250.00,0.00"/>
    <edge id="south_in" from="south" to="centre" type="urban" shape="0.00,-250.00 0.00,0.00"/>
    <edge id="south_out" from="centre" to="south" type="urban" shape="0.00,0.00 0.00,-250.00"/>
    <edge id="west_in" from="west" to="centre" type="urban" shape="-250.00,0.00 0.00,0.00"/>
    <edge id="west_out" from="centre" to="west" type="urban" shape="0.00,0.00 -250.00,0.00"/>
</edges>
