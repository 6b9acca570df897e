<?xml version="1.0" encoding="UTF-8"?>
<!DOCTYPE topology SYSTEM "hwloc2.dtd">
<topology version="2.0">
  <object type="Machine" os_index="0" cpuset="0x00ffffff" complete_cpuset="0x00ffffff" allowed_cpuset="0x00ffffff" nodeset="0x00000003" complete_nodeset="0x00000003" allowed_nodeset="0x00000003" gp_index="1">
    <info name="HostName" value="esc4000"/>
    <object type="Package" os_index="0" cpuset="0x00000fff" complete_cpuset="0x00000fff" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="2">
      <object type="NUMANode" os_index="0" cpuset="0x00000fff" complete_cpuset="0x00000fff" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="3" local_memory="25769803776"/>
      <object type="Core" os_index="0" cpuset="0x00000001" complete_cpuset="0x00000001" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="4">
        <object type="PU" os_index="0" cpuset="0x00000001" complete_cpuset="0x00000001" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="5"/>
      </object>
      <object type="Core" os_index="1" cpuset="0x00000002" complete_cpuset="0x00000002" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="6">
        <object type="PU" os_index="1" cpuset="0x00000002" complete_cpuset="0x00000002" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="7"/>
      </object>
      <object type="Core" os_index="2" cpuset="0x00000004" complete_cpuset="0x00000004" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="8">
        <object type="PU" os_index="2" cpuset="0x00000004" complete_cpuset="0x00000004" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="9"/>
      </object>
      <object type="Core" os_index="3" cpuset="0x00000008" complete_cpuset="0x00000008" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="10">
        <object type="PU" os_index="3" cpuset="0x00000008" complete_cpuset="0x00000008" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="11"/>
      </object>
      <object type="Core" os_index="4" cpuset="0x00000010" complete_cpuset="0x00000010" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="12">
        <object type="PU" os_index="4" cpuset="0x00000010" complete_cpuset="0x00000010" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="13"/>
      </object>
      <object type="Core" os_index="5" cpuset="0x00000020" complete_cpuset="0x00000020" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="14">
        <object type="PU" os_index="5" cpuset="0x00000020" complete_cpuset="0x00000020" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="15"/>
      </object>
      <object type="Core" os_index="6" cpuset="0x00000040" complete_cpuset="0x00000040" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="16">
        <object type="PU" os_index="6" cpuset="0x00000040" complete_cpuset="0x00000040" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="17"/>
      </object>
      <object type="Core" os_index="7" cpuset="0x00000080" complete_cpuset="0x00000080" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="18">
        <object type="PU" os_index="7" cpuset="0x00000080" complete_cpuset="0x00000080" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="19"/>
      </object>
      <object type="Core" os_index="8" cpuset="0x00000100" complete_cpuset="0x00000100" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="20">
        <object type="PU" os_index="8" cpuset="0x00000100" complete_cpuset="0x00000100" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="21"/>
      </object>
      <object type="Core" os_index="9" cpuset="0x00000200" complete_cpuset="0x00000200" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="22">
        <object type="PU" os_index="9" cpuset="0x00000200" complete_cpuset="0x00000200" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="23"/>
      </object>
      <object type="Core" os_index="10" cpuset="0x00000400" complete_cpuset="0x00000400" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="24">
        <object type="PU" os_index="10" cpuset="0x00000400" complete_cpuset="0x00000400" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="25"/>
      </object>
      <object type="Core" os_index="11" cpuset="0x00000800" complete_cpuset="0x00000800" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="26">
        <object type="PU" os_index="11" cpuset="0x00000800" complete_cpuset="0x00000800" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="27"/>
      </object>
    </object>
    <object type="Package" os_index="1" cpuset="0x00fff000" complete_cpuset="0x00fff000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="28">
      <object type="NUMANode" os_index="1" cpuset="0x00fff000" complete_cpuset="0x00fff000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="29" local_memory="25769803776"/>
      <object type="Core" os_index="12" cpuset="0x00001000" complete_cpuset="0x00001000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="30">
        <object type="PU" os_index="12" cpuset="0x00001000" complete_cpuset="0x00001000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="31"/>
      </object>
      <object type="Core" os_index="13" cpuset="0x00002000" complete_cpuset="0x00002000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="32">
        <object type="PU" os_index="13" cpuset="0x00002000" complete_cpuset="0x00002000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="33"/>
      </object>
      <object type="Core" os_index="14" cpuset="0x00004000" complete_cpuset="0x00004000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="34">
        <object type="PU" os_index="14" cpuset="0x00004000" complete_cpuset="0x00004000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="35"/>
      </object>
      <object type="Core" os_index="15" cpuset="0x00008000" complete_cpuset="0x00008000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="36">
        <object type="PU" os_index="15" cpuset="0x00008000" complete_cpuset="0x00008000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="37"/>
      </object>
      <object type="Core" os_index="16" cpuset="0x00010000" complete_cpuset="0x00010000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="38">
        <object type="PU" os_index="16" cpuset="0x00010000" complete_cpuset="0x00010000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="39"/>
      </object>
      <object type="Core" os_index="17" cpuset="0x00020000" complete_cpuset="0x00020000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="40">
        <object type="PU" os_index="17" cpuset="0x00020000" complete_cpuset="0x00020000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="41"/>
      </object>
      <object type="Core" os_index="18" cpuset="0x00040000" complete_cpuset="0x00040000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="42">
        <object type="PU" os_index="18" cpuset="0x00040000" complete_cpuset="0x00040000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="43"/>
      </object>
      <object type="Core" os_index="19" cpuset="0x00080000" complete_cpuset="0x00080000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="44">
        <object type="PU" os_index="19" cpuset="0x00080000" complete_cpuset="0x00080000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="45"/>
      </object>
      <object type="Core" os_index="20" cpuset="0x00100000" complete_cpuset="0x00100000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="46">
        <object type="PU" os_index="20" cpuset="0x00100000" complete_cpuset="0x00100000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="47"/>
      </object>
      <object type="Core" os_index="21" cpuset="0x00200000" complete_cpuset="0x00200000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="48">
        <object type="PU" os_index="21" cpuset="0x00200000" complete_cpuset="0x00200000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="49"/>
      </object>
      <object type="Core" os_index="22" cpuset="0x00400000" complete_cpuset="0x00400000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="50">
        <object type="PU" os_index="22" cpuset="0x00400000" complete_cpuset="0x00400000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="51"/>
      </object>
      <object type="Core" os_index="23" cpuset="0x00800000" complete_cpuset="0x00800000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="52">
        <object type="PU" os_index="23" cpuset="0x00800000" complete_cpuset="0x00800000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="53"/>
      </object>
    </object>
    <object type="Bridge" gp_index="82" bridge_type="0-1" depth="0" bridge_pci="0000:[00-14]">
      <object type="Bridge" gp_index="67" bridge_type="1-1" depth="1" bridge_pci="0000:[01-0a]" pci_busid="0000:00:01.0" pci_type="0604 [8086:3408] [0000:0000] 00" pci_link_speed="8.000000">
        <object type="Bridge" gp_index="66" bridge_type="1-1" depth="2" bridge_pci="0000:[02-0a]" pci_busid="0000:01:00.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="8.000000">
          <object type="Bridge" gp_index="59" bridge_type="1-1" depth="3" bridge_pci="0000:[03-06]" pci_busid="0000:02:08.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="8.000000">
            <object type="Bridge" gp_index="58" bridge_type="1-1" depth="4" bridge_pci="0000:[04-06]" pci_busid="0000:03:00.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="4.000000">
              <object type="Bridge" gp_index="55" bridge_type="1-1" depth="5" bridge_pci="0000:[05-05]" pci_busid="0000:04:08.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="4.000000">
                <object type="PCIDev" gp_index="54" pci_busid="0000:05:00.0" pci_type="0300 [10de:0e22] [10de:0800] a1" pci_link_speed="4.000000">
                  <info name="PCIDevice" value="GeForce GTX 460"/>
                </object>
              </object>
              <object type="Bridge" gp_index="57" bridge_type="1-1" depth="5" bridge_pci="0000:[06-06]" pci_busid="0000:04:09.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="4.000000">
                <object type="PCIDev" gp_index="56" pci_busid="0000:06:00.0" pci_type="0300 [10de:0e22] [10de:0800] a1" pci_link_speed="4.000000">
                  <info name="PCIDevice" value="GeForce GTX 460"/>
                </object>
              </object>
            </object>
          </object>
          <object type="Bridge" gp_index="65" bridge_type="1-1" depth="3" bridge_pci="0000:[07-0a]" pci_busid="0000:02:09.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="8.000000">
            <object type="Bridge" gp_index="64" bridge_type="1-1" depth="4" bridge_pci="0000:[08-0a]" pci_busid="0000:07:00.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="4.000000">
              <object type="Bridge" gp_index="61" bridge_type="1-1" depth="5" bridge_pci="0000:[09-09]" pci_busid="0000:08:08.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="4.000000">
                <object type="PCIDev" gp_index="60" pci_busid="0000:09:00.0" pci_type="0300 [10de:0e22] [10de:0800] a1" pci_link_speed="4.000000">
                  <info name="PCIDevice" value="GeForce GTX 460"/>
                </object>
              </object>
              <object type="Bridge" gp_index="63" bridge_type="1-1" depth="5" bridge_pci="0000:[0a-0a]" pci_busid="0000:08:09.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="4.000000">
                <object type="PCIDev" gp_index="62" pci_busid="0000:0a:00.0" pci_type="0300 [10de:0e22] [10de:0800] a1" pci_link_speed="4.000000">
                  <info name="PCIDevice" value="GeForce GTX 460"/>
                </object>
              </object>
            </object>
          </object>
        </object>
      </object>
      <object type="Bridge" gp_index="81" bridge_type="1-1" depth="1" bridge_pci="0000:[0b-14]" pci_busid="0000:00:02.0" pci_type="0604 [8086:3408] [0000:0000] 00" pci_link_speed="8.000000">
        <object type="Bridge" gp_index="80" bridge_type="1-1" depth="2" bridge_pci="0000:[0c-14]" pci_busid="0000:0b:00.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="8.000000">
          <object type="Bridge" gp_index="73" bridge_type="1-1" depth="3" bridge_pci="0000:[0d-10]" pci_busid="0000:0c:08.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="8.000000">
            <object type="Bridge" gp_index="72" bridge_type="1-1" depth="4" bridge_pci="0000:[0e-10]" pci_busid="0000:0d:00.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="4.000000">
              <object type="Bridge" gp_index="69" bridge_type="1-1" depth="5" bridge_pci="0000:[0f-0f]" pci_busid="0000:0e:08.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="4.000000">
                <object type="PCIDev" gp_index="68" pci_busid="0000:0f:00.0" pci_type="0300 [10de:0e22] [10de:0800] a1" pci_link_speed="4.000000">
                  <info name="PCIDevice" value="GeForce GTX 460"/>
                </object>
              </object>
              <object type="Bridge" gp_index="71" bridge_type="1-1" depth="5" bridge_pci="0000:[10-10]" pci_busid="0000:0e:09.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="4.000000">
                <object type="PCIDev" gp_index="70" pci_busid="0000:10:00.0" pci_type="0300 [10de:0e22] [10de:0800] a1" pci_link_speed="4.000000">
                  <info name="PCIDevice" value="GeForce GTX 460"/>
                </object>
              </object>
            </object>
          </object>
          <object type="Bridge" gp_index="79" bridge_type="1-1" depth="3" bridge_pci="0000:[11-14]" pci_busid="0000:0c:09.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="8.000000">
            <object type="Bridge" gp_index="78" bridge_type="1-1" depth="4" bridge_pci="0000:[12-14]" pci_busid="0000:11:00.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="4.000000">
              <object type="Bridge" gp_index="75" bridge_type="1-1" depth="5" bridge_pci="0000:[13-13]" pci_busid="0000:12:08.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="4.000000">
                <object type="PCIDev" gp_index="74" pci_busid="0000:13:00.0" pci_type="0300 [10de:0e22] [10de:0800] a1" pci_link_speed="4.000000">
                  <info name="PCIDevice" value="GeForce GTX 460"/>
                </object>
              </object>
              <object type="Bridge" gp_index="77" bridge_type="1-1" depth="5" bridge_pci="0000:[14-14]" pci_busid="0000:12:09.0" pci_type="0604 [10b5:8647] [0000:0000] 00" pci_link_speed="4.000000">
                <object type="PCIDev" gp_index="76" pci_busid="0000:14:00.0" pci_type="0300 [10de:0e22] [10de:0800] a1" pci_link_speed="4.000000">
                  <info name="PCIDevice" value="GeForce GTX 460"/>
                </object>
              </object>
            </object>
          </object>
        </object>
      </object>
    </object>
  </object>
</topology>
