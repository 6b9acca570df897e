<?xml version="1.0" encoding="UTF-8"?>
<!DOCTYPE topology SYSTEM "hwloc2.dtd">
<topology version="2.0">
  <object type="Machine" os_index="0" cpuset="0xffffffff" complete_cpuset="0xffffffff" allowed_cpuset="0xffffffff" nodeset="0x0000000f" complete_nodeset="0x0000000f" allowed_nodeset="0x0000000f" gp_index="1">
    <info name="HostName" value="dgx"/>
    <object type="Package" os_index="0" cpuset="0x0000ffff" complete_cpuset="0x0000ffff" nodeset="0x00000003" complete_nodeset="0x00000003" gp_index="2">
      <object type="Group" cpuset="0x000000ff" complete_cpuset="0x000000ff" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="3" kind="1000" subkind="0" dont_merge="0">
        <object type="NUMANode" os_index="0" cpuset="0x000000ff" complete_cpuset="0x000000ff" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="4" local_memory="137438953472"/>
        <object type="Core" os_index="0" cpuset="0x00000001" complete_cpuset="0x00000001" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="5">
          <object type="PU" os_index="0" cpuset="0x00000001" complete_cpuset="0x00000001" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="6"/>
        </object>
        <object type="Core" os_index="1" cpuset="0x00000002" complete_cpuset="0x00000002" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="7">
          <object type="PU" os_index="1" cpuset="0x00000002" complete_cpuset="0x00000002" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="8"/>
        </object>
        <object type="Core" os_index="2" cpuset="0x00000004" complete_cpuset="0x00000004" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="9">
          <object type="PU" os_index="2" cpuset="0x00000004" complete_cpuset="0x00000004" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="10"/>
        </object>
        <object type="Core" os_index="3" cpuset="0x00000008" complete_cpuset="0x00000008" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="11">
          <object type="PU" os_index="3" cpuset="0x00000008" complete_cpuset="0x00000008" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="12"/>
        </object>
        <object type="Core" os_index="4" cpuset="0x00000010" complete_cpuset="0x00000010" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="13">
          <object type="PU" os_index="4" cpuset="0x00000010" complete_cpuset="0x00000010" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="14"/>
        </object>
        <object type="Core" os_index="5" cpuset="0x00000020" complete_cpuset="0x00000020" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="15">
          <object type="PU" os_index="5" cpuset="0x00000020" complete_cpuset="0x00000020" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="16"/>
        </object>
        <object type="Core" os_index="6" cpuset="0x00000040" complete_cpuset="0x00000040" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="17">
          <object type="PU" os_index="6" cpuset="0x00000040" complete_cpuset="0x00000040" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="18"/>
        </object>
        <object type="Core" os_index="7" cpuset="0x00000080" complete_cpuset="0x00000080" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="19">
          <object type="PU" os_index="7" cpuset="0x00000080" complete_cpuset="0x00000080" nodeset="0x00000001" complete_nodeset="0x00000001" gp_index="20"/>
        </object>
        <object type="Bridge" gp_index="29" bridge_type="0-1" depth="0" bridge_pci="0000:[00-04]">
          <object type="Bridge" gp_index="28" bridge_type="1-1" depth="1" bridge_pci="0000:[01-04]" pci_busid="0000:00:01.0" pci_type="0604 [1022:1483] [0000:0000] 00" pci_link_speed="31.500000">
            <object type="Bridge" gp_index="27" bridge_type="1-1" depth="2" bridge_pci="0000:[02-04]" pci_busid="0000:01:00.0" pci_type="0604 [1000:c010] [0000:0000] 00" pci_link_speed="31.500000">
              <object type="Bridge" gp_index="23" bridge_type="1-1" depth="3" bridge_pci="0000:[03-03]" pci_busid="0000:02:08.0" pci_type="0604 [1000:c010] [0000:0000] 00" pci_link_speed="31.500000">
                <object type="PCIDev" gp_index="21" pci_busid="0000:03:00.0" pci_type="0302 [10de:20b0] [10de:134f] a1" pci_link_speed="31.500000">
                  <info name="PCIDevice" value="A100-SXM4-40GB"/>
                  <object type="OSDev" gp_index="22" name="nvml0" subtype="NVML" osdev_type="1"/>
                </object>
              </object>
              <object type="Bridge" gp_index="26" bridge_type="1-1" depth="3" bridge_pci="0000:[04-04]" pci_busid="0000:02:09.0" pci_type="0604 [1000:c010] [0000:0000] 00" pci_link_speed="31.500000">
                <object type="PCIDev" gp_index="24" pci_busid="0000:04:00.0" pci_type="0302 [10de:20b0] [10de:134f] a1" pci_link_speed="31.500000">
                  <info name="PCIDevice" value="A100-SXM4-40GB"/>
                  <object type="OSDev" gp_index="25" name="nvml1" subtype="NVML" osdev_type="1"/>
                </object>
              </object>
            </object>
          </object>
        </object>
      </object>
      <object type="Group" cpuset="0x0000ff00" complete_cpuset="0x0000ff00" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="30" kind="1000" subkind="0" dont_merge="0">
        <object type="NUMANode" os_index="1" cpuset="0x0000ff00" complete_cpuset="0x0000ff00" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="31" local_memory="137438953472"/>
        <object type="Core" os_index="8" cpuset="0x00000100" complete_cpuset="0x00000100" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="32">
          <object type="PU" os_index="8" cpuset="0x00000100" complete_cpuset="0x00000100" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="33"/>
        </object>
        <object type="Core" os_index="9" cpuset="0x00000200" complete_cpuset="0x00000200" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="34">
          <object type="PU" os_index="9" cpuset="0x00000200" complete_cpuset="0x00000200" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="35"/>
        </object>
        <object type="Core" os_index="10" cpuset="0x00000400" complete_cpuset="0x00000400" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="36">
          <object type="PU" os_index="10" cpuset="0x00000400" complete_cpuset="0x00000400" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="37"/>
        </object>
        <object type="Core" os_index="11" cpuset="0x00000800" complete_cpuset="0x00000800" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="38">
          <object type="PU" os_index="11" cpuset="0x00000800" complete_cpuset="0x00000800" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="39"/>
        </object>
        <object type="Core" os_index="12" cpuset="0x00001000" complete_cpuset="0x00001000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="40">
          <object type="PU" os_index="12" cpuset="0x00001000" complete_cpuset="0x00001000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="41"/>
        </object>
        <object type="Core" os_index="13" cpuset="0x00002000" complete_cpuset="0x00002000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="42">
          <object type="PU" os_index="13" cpuset="0x00002000" complete_cpuset="0x00002000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="43"/>
        </object>
        <object type="Core" os_index="14" cpuset="0x00004000" complete_cpuset="0x00004000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="44">
          <object type="PU" os_index="14" cpuset="0x00004000" complete_cpuset="0x00004000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="45"/>
        </object>
        <object type="Core" os_index="15" cpuset="0x00008000" complete_cpuset="0x00008000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="46">
          <object type="PU" os_index="15" cpuset="0x00008000" complete_cpuset="0x00008000" nodeset="0x00000002" complete_nodeset="0x00000002" gp_index="47"/>
        </object>
        <object type="Bridge" gp_index="56" bridge_type="0-1" depth="0" bridge_pci="0000:[05-09]">
          <object type="Bridge" gp_index="55" bridge_type="1-1" depth="1" bridge_pci="0000:[06-09]" pci_busid="0000:05:01.0" pci_type="0604 [1022:1483] [0000:0000] 00" pci_link_speed="31.500000">
            <object type="Bridge" gp_index="54" bridge_type="1-1" depth="2" bridge_pci="0000:[07-09]" pci_busid="0000:06:00.0" pci_type="0604 [1000:c010] [0000:0000] 00" pci_link_speed="31.500000">
              <object type="Bridge" gp_index="50" bridge_type="1-1" depth="3" bridge_pci="0000:[08-08]" pci_busid="0000:07:08.0" pci_type="0604 [1000:c010] [0000:0000] 00" pci_link_speed="31.500000">
                <object type="PCIDev" gp_index="48" pci_busid="0000:08:00.0" pci_type="0302 [10de:20b0] [10de:134f] a1" pci_link_speed="31.500000">
                  <info name="PCIDevice" value="A100-SXM4-40GB"/>
                  <object type="OSDev" gp_index="49" name="nvml2" subtype="NVML" osdev_type="1"/>
                </object>
              </object>
              <object type="Bridge" gp_index="53" bridge_type="1-1" depth="3" bridge_pci="0000:[09-09]" pci_busid="0000:07:09.0" pci_type="0604 [1000:c010] [0000:0000] 00" pci_link_speed="31.500000">
                <object type="PCIDev" gp_index="51" pci_busid="0000:09:00.0" pci_type="0302 [10de:20b0] [10de:134f] a1" pci_link_speed="31.500000">
                  <info name="PCIDevice" value="A100-SXM4-40GB"/>
                  <object type="OSDev" gp_index="52" name="nvml3" subtype="NVML" osdev_type="1"/>
                </object>
              </object>
            </object>
          </object>
        </object>
      </object>
    </object>
    <object type="Package" os_index="1" cpuset="0xffff0000" complete_cpuset="0xffff0000" nodeset="0x0000000c" complete_nodeset="0x0000000c" gp_index="57">
      <object type="Group" cpuset="0x00ff0000" complete_cpuset="0x00ff0000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="58" kind="1000" subkind="0" dont_merge="0">
        <object type="NUMANode" os_index="2" cpuset="0x00ff0000" complete_cpuset="0x00ff0000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="59" local_memory="137438953472"/>
        <object type="Core" os_index="16" cpuset="0x00010000" complete_cpuset="0x00010000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="60">
          <object type="PU" os_index="16" cpuset="0x00010000" complete_cpuset="0x00010000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="61"/>
        </object>
        <object type="Core" os_index="17" cpuset="0x00020000" complete_cpuset="0x00020000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="62">
          <object type="PU" os_index="17" cpuset="0x00020000" complete_cpuset="0x00020000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="63"/>
        </object>
        <object type="Core" os_index="18" cpuset="0x00040000" complete_cpuset="0x00040000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="64">
          <object type="PU" os_index="18" cpuset="0x00040000" complete_cpuset="0x00040000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="65"/>
        </object>
        <object type="Core" os_index="19" cpuset="0x00080000" complete_cpuset="0x00080000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="66">
          <object type="PU" os_index="19" cpuset="0x00080000" complete_cpuset="0x00080000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="67"/>
        </object>
        <object type="Core" os_index="20" cpuset="0x00100000" complete_cpuset="0x00100000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="68">
          <object type="PU" os_index="20" cpuset="0x00100000" complete_cpuset="0x00100000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="69"/>
        </object>
        <object type="Core" os_index="21" cpuset="0x00200000" complete_cpuset="0x00200000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="70">
          <object type="PU" os_index="21" cpuset="0x00200000" complete_cpuset="0x00200000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="71"/>
        </object>
        <object type="Core" os_index="22" cpuset="0x00400000" complete_cpuset="0x00400000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="72">
          <object type="PU" os_index="22" cpuset="0x00400000" complete_cpuset="0x00400000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="73"/>
        </object>
        <object type="Core" os_index="23" cpuset="0x00800000" complete_cpuset="0x00800000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="74">
          <object type="PU" os_index="23" cpuset="0x00800000" complete_cpuset="0x00800000" nodeset="0x00000004" complete_nodeset="0x00000004" gp_index="75"/>
        </object>
        <object type="Bridge" gp_index="84" bridge_type="0-1" depth="0" bridge_pci="0000:[0a-0e]">
          <object type="Bridge" gp_index="83" bridge_type="1-1" depth="1" bridge_pci="0000:[0b-0e]" pci_busid="0000:0a:01.0" pci_type="0604 [1022:1483] [0000:0000] 00" pci_link_speed="31.500000">
            <object type="Bridge" gp_index="82" bridge_type="1-1" depth="2" bridge_pci="0000:[0c-0e]" pci_busid="0000:0b:00.0" pci_type="0604 [1000:c010] [0000:0000] 00" pci_link_speed="31.500000">
              <object type="Bridge" gp_index="78" bridge_type="1-1" depth="3" bridge_pci="0000:[0d-0d]" pci_busid="0000:0c:08.0" pci_type="0604 [1000:c010] [0000:0000] 00" pci_link_speed="31.500000">
                <object type="PCIDev" gp_index="76" pci_busid="0000:0d:00.0" pci_type="0302 [10de:20b0] [10de:134f] a1" pci_link_speed="31.500000">
                  <info name="PCIDevice" value="A100-SXM4-40GB"/>
                  <object type="OSDev" gp_index="77" name="nvml4" subtype="NVML" osdev_type="1"/>
                </object>
              </object>
              <object type="Bridge" gp_index="81" bridge_type="1-1" depth="3" bridge_pci="0000:[0e-0e]" pci_busid="0000:0c:09.0" pci_type="0604 [1000:c010] [0000:0000] 00" pci_link_speed="31.500000">
                <object type="PCIDev" gp_index="79" pci_busid="0000:0e:00.0" pci_type="0302 [10de:20b0] [10de:134f] a1" pci_link_speed="31.500000">
                  <info name="PCIDevice" value="A100-SXM4-40GB"/>
                  <object type="OSDev" gp_index="80" name="nvml5" subtype="NVML" osdev_type="1"/>
                </object>
              </object>
            </object>
          </object>
        </object>
      </object>
      <object type="Group" cpuset="0xff000000" complete_cpuset="0xff000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="85" kind="1000" subkind="0" dont_merge="0">
        <object type="NUMANode" os_index="3" cpuset="0xff000000" complete_cpuset="0xff000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="86" local_memory="137438953472"/>
        <object type="Core" os_index="24" cpuset="0x01000000" complete_cpuset="0x01000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="87">
          <object type="PU" os_index="24" cpuset="0x01000000" complete_cpuset="0x01000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="88"/>
        </object>
        <object type="Core" os_index="25" cpuset="0x02000000" complete_cpuset="0x02000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="89">
          <object type="PU" os_index="25" cpuset="0x02000000" complete_cpuset="0x02000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="90"/>
        </object>
        <object type="Core" os_index="26" cpuset="0x04000000" complete_cpuset="0x04000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="91">
          <object type="PU" os_index="26" cpuset="0x04000000" complete_cpuset="0x04000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="92"/>
        </object>
        <object type="Core" os_index="27" cpuset="0x08000000" complete_cpuset="0x08000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="93">
          <object type="PU" os_index="27" cpuset="0x08000000" complete_cpuset="0x08000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="94"/>
        </object>
        <object type="Core" os_index="28" cpuset="0x10000000" complete_cpuset="0x10000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="95">
          <object type="PU" os_index="28" cpuset="0x10000000" complete_cpuset="0x10000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="96"/>
        </object>
        <object type="Core" os_index="29" cpuset="0x20000000" complete_cpuset="0x20000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="97">
          <object type="PU" os_index="29" cpuset="0x20000000" complete_cpuset="0x20000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="98"/>
        </object>
        <object type="Core" os_index="30" cpuset="0x40000000" complete_cpuset="0x40000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="99">
          <object type="PU" os_index="30" cpuset="0x40000000" complete_cpuset="0x40000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="100"/>
        </object>
        <object type="Core" os_index="31" cpuset="0x80000000" complete_cpuset="0x80000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="101">
          <object type="PU" os_index="31" cpuset="0x80000000" complete_cpuset="0x80000000" nodeset="0x00000008" complete_nodeset="0x00000008" gp_index="102"/>
        </object>
        <object type="Bridge" gp_index="111" bridge_type="0-1" depth="0" bridge_pci="0000:[0f-13]">
          <object type="Bridge" gp_index="110" bridge_type="1-1" depth="1" bridge_pci="0000:[10-13]" pci_busid="0000:0f:01.0" pci_type="0604 [1022:1483] [0000:0000] 00" pci_link_speed="31.500000">
            <object type="Bridge" gp_index="109" bridge_type="1-1" depth="2" bridge_pci="0000:[11-13]" pci_busid="0000:10:00.0" pci_type="0604 [1000:c010] [0000:0000] 00" pci_link_speed="31.500000">
              <object type="Bridge" gp_index="105" bridge_type="1-1" depth="3" bridge_pci="0000:[12-12]" pci_busid="0000:11:08.0" pci_type="0604 [1000:c010] [0000:0000] 00" pci_link_speed="31.500000">
                <object type="PCIDev" gp_index="103" pci_busid="0000:12:00.0" pci_type="0302 [10de:20b0] [10de:134f] a1" pci_link_speed="31.500000">
                  <info name="PCIDevice" value="A100-SXM4-40GB"/>
                  <object type="OSDev" gp_index="104" name="nvml6" subtype="NVML" osdev_type="1"/>
                </object>
              </object>
              <object type="Bridge" gp_index="108" bridge_type="1-1" depth="3" bridge_pci="0000:[13-13]" pci_busid="0000:11:09.0" pci_type="0604 [1000:c010] [0000:0000] 00" pci_link_speed="31.500000">
                <object type="PCIDev" gp_index="106" pci_busid="0000:13:00.0" pci_type="0302 [10de:20b0] [10de:134f] a1" pci_link_speed="31.500000">
                  <info name="PCIDevice" value="A100-SXM4-40GB"/>
                  <object type="OSDev" gp_index="107" name="nvml7" subtype="NVML" osdev_type="1"/>
                </object>
              </object>
            </object>
          </object>
        </object>
      </object>
    </object>
  </object>
  <distances2 type="OSDev" nbobjs="8" kind="9" name="NVLinkBandwidth" indexing="gp">
    <indexes length="26">22 25 49 52 77 80 104 107 </indexes>
    <u64values length="51">0 300000 300000 300000 300000 300000 300000 300000 </u64values>
    <u64values length="51">300000 0 300000 300000 300000 300000 300000 300000 </u64values>
    <u64values length="51">300000 300000 0 300000 300000 300000 300000 300000 </u64values>
    <u64values length="51">300000 300000 300000 0 300000 300000 300000 300000 </u64values>
    <u64values length="51">300000 300000 300000 300000 0 300000 300000 300000 </u64values>
    <u64values length="51">300000 300000 300000 300000 300000 0 300000 300000 </u64values>
    <u64values length="51">300000 300000 300000 300000 300000 300000 0 300000 </u64values>
    <u64values length="51">300000 300000 300000 300000 300000 300000 300000 0 </u64values>
  </distances2>
</topology>
