// Proves that lcm-spy can decode the rig's messages: it builds lcm-spy's own
// type database (lcm.spy.LCMTypeDatabase scans the CLASSPATH exactly as
// lcm-spy does), looks up the fingerprint of an encoded message read from a
// file, decodes it with the class found and prints the class and its fields.
//   java -cp lcm.jar:rig_lcmtypes.jar:. SpyTypesCheck MESSAGE_FILE
import java.io.DataInputStream;
import java.io.ByteArrayInputStream;
import java.lang.reflect.Field;
import java.nio.file.Files;
import java.nio.file.Paths;

public class SpyTypesCheck {
  public static void main(String[] args) throws Exception {
    byte[] data = Files.readAllBytes(Paths.get(args[0]));
    lcm.spy.LCMTypeDatabase db = new lcm.spy.LCMTypeDatabase();
    long fingerprint = new DataInputStream(new ByteArrayInputStream(data)).readLong();
    Class<?> cls = db.getClassByFingerprint(fingerprint);
    if (cls == null) {
      System.out.println("NOT FOUND " + Long.toHexString(fingerprint));
      System.exit(1);
    }
    Object msg = cls.getConstructor(byte[].class).newInstance((Object) data);
    System.out.println("class " + cls.getName());
    for (Field f : cls.getFields()) {
      if (java.lang.reflect.Modifier.isStatic(f.getModifiers())) continue;
      Object v = f.get(msg);
      System.out.println(f.getName() + " = " + (v instanceof double[] ? java.util.Arrays.toString((double[]) v) : v));
    }
  }
}
